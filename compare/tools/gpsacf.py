# Autocorrelation of raw GPS north/east error vs truth (delay 100 ms): white or correlated?
import sys, math, numpy as np
T=np.genfromtxt(sys.argv[1],delimiter=',',names=True); S=sys.argv[2]; t0,t1=float(sys.argv[3]),float(sys.argv[4])
tt=T['time_usec']; a=6378137.0; lat0=math.radians(T['lat_deg'][0])
dn=[];de=[]
for l in open(S):
    c=l.split(',')
    if c[1]!='gps' or int(c[21])<3: continue
    t=int(c[0])-100000
    if t/1e6<t0 or t/1e6>t1: continue
    la=np.interp(t,tt,T['lat_deg']); lo=np.interp(t,tt,T['lon_deg'])
    dn.append(math.radians(float(c[13])-la)*a); de.append(math.radians(float(c[14])-lo)*a*math.cos(lat0))
for name,x in [('n',np.array(dn)),('e',np.array(de))]:
    x=x-x.mean(); v=np.mean(x*x)
    acf=[np.mean(x[:-k]*x[k:])/v for k in (1,2,5,10,25,50,125)]
    print(name,'std',round(math.sqrt(v),3),'acf lag 1,2,5,10,25,50,125 fixes:',[round(r,2) for r in acf])
d=np.diff(np.array(dn)); print('std of fix-to-fix difference n:',round(d.std(),3))
