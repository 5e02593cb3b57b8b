# hpos / yaw error per time segment for two estimates CSVs vs truth (dev analysis).
import sys, math, numpy as np
T=np.genfromtxt(sys.argv[1],delimiter=',',names=True); tt=T['time_usec']; a=6378137.0; lat0=math.radians(T['lat_deg'][0])
t0,t1,step=float(sys.argv[2]),float(sys.argv[3]),float(sys.argv[4])
def err(path):
    E=np.genfromtxt(path,delimiter=',',names=True,dtype=None,encoding=None)
    t=E['time_usec']; m=(t>t0*1e6)&(t<t1*1e6); t=t[m]
    la=np.interp(t,tt,T['lat_deg']); lo=np.interp(t,tt,T['lon_deg']); ya=np.interp(t,tt,np.unwrap(np.radians(T['yaw_deg'])))
    dn=np.radians(E['lat_deg'][m]-la)*a; de=np.radians(E['lon_deg'][m]-lo)*a*math.cos(lat0)
    dy=(E['yaw_deg'][m]-np.degrees(ya)+180)%360-180
    sp=np.hypot(np.interp(t,tt,T['vn']),np.interp(t,tt,T['ve']))
    return t/1e6,np.hypot(dn,de),dy,sp,dn,de
A=err(sys.argv[5]); B=err(sys.argv[6])
print('seg_s  speed  hposA hposB  yawA yawB  (A=%s B=%s)'%(sys.argv[5].split('/')[-1],sys.argv[6].split('/')[-1]))
s=t0
while s<t1:
    ma=(A[0]>=s)&(A[0]<s+step); mb=(B[0]>=s)&(B[0]<s+step)
    r=lambda x: math.sqrt(np.mean(np.square(x))) if len(x) else float('nan')
    print(f"{s:5.0f} {np.mean(A[3][ma]):5.1f} {r(A[1][ma]):5.2f} {r(B[1][mb]):5.2f} {r(A[2][ma]):5.2f} {r(B[2][mb]):5.2f}  meanNE A {np.mean(A[4][ma]):5.2f},{np.mean(A[5][ma]):5.2f} B {np.mean(B[4][mb]):5.2f},{np.mean(B[5][mb]):5.2f}")
    s+=step
