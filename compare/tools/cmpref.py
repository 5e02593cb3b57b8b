import sys, numpy as np, math
E=np.genfromtxt(sys.argv[1],delimiter=',',names=True,dtype=None,encoding=None)
R=np.genfromtxt(sys.argv[2],delimiter=',',names=True)
rt=R['time_usec']
d={'roll':[],'pitch':[],'yaw':[],'vn':[],'ve':[],'vd':[]}
for r in E:
    i=np.searchsorted(rt,r['time_usec'])
    if i<=0 or i>=len(rt): continue
    j=i if abs(rt[i]-r['time_usec'])<abs(rt[i-1]-r['time_usec']) else i-1
    if abs(rt[j]-r['time_usec'])>30000: continue
    for k in ('roll','pitch','yaw'):
        d[k].append((r[k+'_deg']-R[k+'_deg'][j]+180)%360-180)
    for k,rk in (('vn','vx_mps'),('ve','vy_mps'),('vd','vz_mps')):
        if not math.isnan(R[rk][j]): d[k].append(r[k]-R[rk][j])
rms=lambda v: math.sqrt(np.mean(np.square(v))) if len(v) else float('nan')
print(' '.join(f"{k}_rms {rms(v):.2f}" for k,v in d.items()), f"n {len(d['roll'])}", f"yaw_mean {np.mean(d['yaw']) if d['yaw'] else 0:.2f}")
