# summary.txt (run_comparison.sh output) → markdown tables for docs/comparison.md.
import re, sys
L=open(sys.argv[1]).read().splitlines()
def kv(s): 
    t=s.split(); return {t[i]:t[i+1] for i in range(0,len(t)-1,2)}
R={}
for l in L:
    m=re.match(r'(\S+) fusion_imu=(\S+) (mavnav|fusion_nav): (.*)',l)
    if m: R[(m[1],m[2],m[3])]=kv(m[4]); continue
    m=re.match(r'(\S+) fusion_imu=(\S+) timing: (mavnav|fusion-nav)\s+(\d+)\s+([\d.]+)\s+(\d+)',l)
    if m: R.setdefault((m[1],m[2],'t'+m[3]),{})['sps']=m[6]
lower={'in2sig_h':None}
truth_keys=[('tilt_rms','tilt RMS, °'),('tilt_max','tilt max, °'),('yaw_rms','yaw RMS, °'),('vel_rms','vel RMS, m/s'),('vd_rms','vd RMS, m/s'),('hpos_rms','hpos RMS, m'),('hpos_max','hpos max, m'),('vpos_rms','vpos RMS, m'),('in2sig_h','within 2σ (N and E), nominal ≈0.91')]
ref_keys=[('roll_rms','roll RMS vs EKF, °'),('pitch_rms','pitch RMS vs EKF, °'),('yaw_rms','yaw RMS vs EKF, °'),('vn_rms','vn RMS vs EKF, m/s'),('ve_rms','ve RMS vs EKF, m/s'),('vd_rms','vd RMS vs EKF, m/s')]
def win(k,a,b):
    a,b=float(a),float(b)
    if k=='in2sig_h': a,b=abs(a-0.911),abs(b-0.911)
    return 'mavnav' if a<b else ('fusion-nav' if b<a else 'tie')
for fl in ['sitl','sitl50','faults','erle']:
    keys=ref_keys if fl=='erle' else truth_keys
    print(f'\n#### {fl}\n')
    print('| figure | mavnav | fusion-nav (mavnav IMU figures) | ratio | better | fusion-nav (own IMU tuning) | ratio | better |')
    print('|---|---:|---:|---:|---|---:|---:|---|')
    for k,name in keys:
        m=R[(fl,'mavnav','mavnav')][k]; a=R[(fl,'mavnav','fusion_nav')][k]; b=R[(fl,'own','fusion_nav')][k]
        r=lambda x,y: f'{float(x)/float(y):.2f}' if float(y)!=0 else '–'
        print(f'| {name} | {m} | {a} | {r(m,a)} | {win(k,m,a)} | {b} | {r(m,b)} | {win(k,m,b)} |')
    ms=R[(fl,'mavnav','tmavnav')]['sps']; fa=R[(fl,'mavnav','tfusion-nav')]['sps']; mo=R[(fl,'own','tmavnav')]['sps']; fb=R[(fl,'own','tfusion-nav')]['sps']
    print(f'| IMU samples/s (median of 9) | {ms} / {mo} | {fa} | {int(ms)/int(fa):.2f} | {"mavnav" if int(ms)>int(fa) else "fusion-nav"} | {fb} | {int(mo)/int(fb):.2f} | {"mavnav" if int(mo)>int(fb) else "fusion-nav"} |')
