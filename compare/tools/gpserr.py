# Raw GPS horizontal error vs truth, for several assumed delays (dev analysis).
import sys, math, numpy as np
T=np.genfromtxt(sys.argv[1],delimiter=',',names=True); S=sys.argv[2]; t0,t1=float(sys.argv[3]),float(sys.argv[4])
tt=T['time_usec']; a=6378137.0; lat0=math.radians(T['lat_deg'][0])
rows=[l.split(',') for l in open(S) if ',gps,' in l]
for d in [0,50,100,150,200]:
    e=[];ev=[]
    for c in rows:
        if c[21]=='' or int(c[21])<3: continue
        t=int(c[0])-d*1000
        if t/1e6<t0 or t/1e6>t1: continue
        j=np.searchsorted(tt,t); j=min(max(j,1),len(tt)-1)
        # interpolate truth
        f=(t-tt[j-1])/(tt[j]-tt[j-1])
        la=T['lat_deg'][j-1]+f*(T['lat_deg'][j]-T['lat_deg'][j-1]); lo=T['lon_deg'][j-1]+f*(T['lon_deg'][j]-T['lon_deg'][j-1])
        vn=T['vn'][j-1]+f*(T['vn'][j]-T['vn'][j-1]); ve=T['ve'][j-1]+f*(T['ve'][j]-T['ve'][j-1])
        dn=math.radians(float(c[13])-la)*a; de=math.radians(float(c[14])-lo)*a*math.cos(lat0)
        e.append(math.hypot(dn,de)); ev.append(math.hypot(float(c[16])-vn,float(c[17])-ve))
    print(f"delay {d} ms: gps hpos rms {math.sqrt(np.mean(np.square(e))):.3f} max {max(e):.2f}  vel rms {math.sqrt(np.mean(np.square(ev))):.3f} n={len(e)}")
