# Dev cross-check: decode a tlog with pymavlink into the mavnav samples CSV format.
import sys, math, os
os.environ['MAVLINK20']='1'
from pymavlink import mavutil
src, out = sys.argv[1], sys.argv[2]
imu_src = sys.argv[3] if len(sys.argv)>3 else 'highres'
m = mavutil.mavlink_connection(src, dialect='ardupilotmega')
rows=[]
unix_off=None
seen_gps=set()
while True:
    msg = m.recv_match(blocking=False)
    if msg is None: break
    t = msg.get_type()
    if msg.get_srcSystem()!=1: continue
    if t=='SYSTEM_TIME':
        if msg.time_unix_usec>0: unix_off = msg.time_unix_usec - msg.time_boot_ms*1000
    elif t=='HIGHRES_IMU' and imu_src=='highres':
        fu=msg.fields_updated
        rows.append((msg.time_usec,'imu',[msg.xacc,msg.yacc,msg.zacc,msg.xgyro,msg.ygyro,msg.zgyro]))
        if fu & 0x1C0 == 0x1C0 and not math.isnan(msg.xmag):
            rows.append((msg.time_usec,'mag',[msg.xmag,msg.ymag,msg.zmag]))
    elif t=='SCALED_IMU' and imu_src=='scaled':
        tt=msg.time_boot_ms*1000
        rows.append((tt,'imu',[msg.xacc*9.80665e-3,msg.yacc*9.80665e-3,msg.zacc*9.80665e-3,msg.xgyro*1e-3,msg.ygyro*1e-3,msg.zgyro*1e-3]))
        rows.append((tt,'mag',[msg.xmag*1e-3,msg.ymag*1e-3,msg.zmag*1e-3]))
    elif t=='SCALED_PRESSURE':
        rows.append((msg.time_boot_ms*1000,'baro',[msg.press_abs*100.0]))
    elif t=='GPS_RAW_INT':
        tu=msg.time_usec
        if tu>1e15:
            if unix_off is None: continue
            tu = tu-unix_off
        key=tu
        if key in seen_gps: continue
        seen_gps.add(key)
        vel = msg.vel/100.0; cog=math.radians(msg.cog/100.0)
        rows.append((tu,'gps',[msg.lat*1e-7,msg.lon*1e-7,msg.alt*1e-3,vel*math.cos(cog),vel*math.sin(cog),
             msg.h_acc*1e-3 if msg.h_acc else '', msg.v_acc*1e-3 if msg.v_acc else '', msg.vel_acc*1e-3 if msg.vel_acc else '', msg.fix_type, msg.satellites_visible]))
rows.sort(key=lambda r:(r[0], ['imu','mag','baro','gps'].index(r[1])))
with open(out,'w') as f:
    f.write('time_usec,sensor,ax,ay,az,gx,gy,gz,mx,my,mz,pressure_pa,temperature_c,lat_deg,lon_deg,alt_m,vn,ve,h_acc_m,v_acc_m,vel_acc_mps,fix_type,satellites\n')
    for t,s,v in rows:
        c=['']*21
        if s=='imu': c[0:6]=v
        elif s=='mag': c[6:9]=v
        elif s=='baro': c[9]=v[0]
        else:
            c[11:16]=v[0:5]; c[16:19]=v[5:8]; c[19]=v[8]; c[20]=v[9]
        f.write(f"{int(t)},{s},"+",".join(str(x) for x in c)+"\n")
print(len(rows))
