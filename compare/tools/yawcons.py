# Fraction of rows whose yaw error is within 2σ of the estimator's own yaw_std_deg (dev analysis).
import sys, math, numpy as np
T=np.genfromtxt(sys.argv[2],delimiter=',',names=True); E=np.genfromtxt(sys.argv[1],delimiter=',',names=True,dtype=None,encoding=None)
t0,t1=float(sys.argv[3])*1e6,float(sys.argv[4])*1e6
m=(E['time_usec']>t0)&(E['time_usec']<t1); t=E['time_usec'][m]
ya=np.degrees(np.interp(t,T['time_usec'],np.unwrap(np.radians(T['yaw_deg']))))
dy=(E['yaw_deg'][m]-ya+180)%360-180
print(f"yaw within 2σ {np.mean(np.abs(dy)<2*E['yaw_std_deg'][m]):.3f}  median yaw σ {np.median(E['yaw_std_deg'][m]):.2f}°  rms yaw err {math.sqrt(np.mean(dy*dy)):.2f}°")
