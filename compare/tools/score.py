#!/usr/bin/env python3
# Dev scorer: estimates CSV vs truth CSV (sitl-ardupilot format), like the dataset's score.py figures.
import sys, csv, math, bisect
import numpy as np
est=sys.argv[1]; truth=sys.argv[2]; t0=float(sys.argv[3]) if len(sys.argv)>3 else 51; t1=float(sys.argv[4]) if len(sys.argv)>4 else 234
T=np.genfromtxt(truth,delimiter=',',names=True)
E=np.genfromtxt(est,delimiter=',',names=True,dtype=None,encoding=None)
tt=T['time_usec']
def qmul(a,b):
    w1,x1,y1,z1=a; w2,x2,y2,z2=b
    return np.array([w1*w2-x1*x2-y1*y2-z1*z2, w1*x2+x1*w2+y1*z2-z1*y2, w1*y2-x1*z2+y1*w2+z1*x2, w1*z2+x1*y2-y1*x2+z1*w2])
lat0=math.radians(T['lat_deg'][0]); lon0=math.radians(T['lon_deg'][0]); a=6378137.0
res={'tilt':[],'yaw':[],'vel':[],'vd':[],'hpos':[],'vpos':[],'in2s':[]}
for r in E:
    t=r['time_usec']/1e6
    if t<t0 or t>t1: continue
    i=np.searchsorted(tt, r['time_usec'])
    if i<=0 or i>=len(tt): continue
    j=i if abs(tt[i]-r['time_usec'])<abs(tt[i-1]-r['time_usec']) else i-1
    if abs(tt[j]-r['time_usec'])>20000: continue
    qt=np.array([T['qw'][j],T['qx'][j],T['qy'][j],T['qz'][j]]); qe=np.array([r['qw'],r['qx'],r['qy'],r['qz']])
    qe_inv=qe*np.array([1,-1,-1,-1])
    # error rotation in body: q_err = qe^-1 * qt
    d=qmul(qe_inv,qt)
    # tilt = angle between body z axes; yaw diff
    def zaxis(q):
        w,x,y,z=q; return np.array([2*(x*z+w*y),2*(y*z-w*x),1-2*(x*x+y*y)])
    ca=np.clip(np.dot(zaxis(qt),zaxis(qe)),-1,1); res['tilt'].append(math.degrees(math.acos(ca)))
    dy=(r['yaw_deg']-T['yaw_deg'][j]+180)%360-180; res['yaw'].append(dy)
    dv=np.array([r['vn']-T['vn'][j],r['ve']-T['ve'][j],r['vd']-T['vd'][j]]); res['vel'].append(np.linalg.norm(dv)); res['vd'].append(dv[2])
    if isinstance(r['lat_deg'],float) and not math.isnan(r['lat_deg']):
        dn=math.radians(r['lat_deg']-T['lat_deg'][j])*a; de=math.radians(r['lon_deg']-T['lon_deg'][j])*a*math.cos(lat0)
        res['hpos'].append(math.hypot(dn,de)); res['vpos'].append(r['alt_m']-T['alt_m'][j])
        s=[r['pos_std_n'],r['pos_std_e']]
        res['in2s'].append(abs(dn)<2*s[0] and abs(de)<2*s[1])
rms=lambda v: math.sqrt(np.mean(np.square(v))) if len(v) else float('nan')
print(f"rows {len(res['tilt'])} tilt_rms {rms(res['tilt']):.3f} tilt_max {max(res['tilt']):.2f} yaw_rms {rms(res['yaw']):.2f} yaw_mean {np.mean(res['yaw']):.2f} vel_rms {rms(res['vel']):.3f} vd_rms {rms(res['vd']):.3f} hpos_rms {rms(res['hpos']):.2f} hpos_max {max(res['hpos']) if res['hpos'] else 0:.2f} vpos_rms {rms(res['vpos']):.2f} in2sig_h {np.mean(res['in2s']) if res['in2s'] else 0:.3f}")
