#!/usr/bin/env python3
"""A quick SVM baseline on simulated field datasets (a realism check, not part of the
tests). For each dataset folder given: band-pass 18-20 kHz, envelope (Hilbert), the
0.3 s window 0.5-0.2 s before impact as a positive and four random 0.3 s windows per
negative recording, each window divided by its own mean (the paper normalises per 0.3 s
window), 2.5 ms means as 120 features, RBF SVM trained on day 1 and tested on day 2.

    cargo run --release -p aurasense-cli -- simulate --scenario field-static-arm --seed 7 \
        --trials 6 --days 2 --negatives 16 --out /tmp/sim-fsa
    python3 crates/lsw-sim/tools/svm_baseline.py /tmp/sim-fsa
"""
import json, sys, numpy as np, scipy.signal as ss
from scipy.io import wavfile
from sklearn.svm import SVC
from sklearn.preprocessing import StandardScaler
fs=96000
sos=ss.butter(4,[18000,20000],btype='band',fs=fs,output='sos')
def env(x):
    return np.abs(ss.hilbert(ss.sosfilt(sos,x)))
def feat(e,t0):
    a=int(t0*fs); w=e[a:a+int(0.3*fs)]
    m=w[:len(w)//240*240].reshape(-1,240).mean(1)
    return m/m.mean()-1.0      # the window normalised by its own level (paper: normalised per 0.3 s)
rng=np.random.default_rng(0)
for ds in sys.argv[1:]:
    man=json.load(open(ds+'/manifest.json'))['recordings']
    X={1:[],2:[]}; Y={1:[],2:[]}
    for r in man:
        sr,x=wavfile.read(ds+'/'+r['file']); e=env(x.astype(np.float64))
        if r['impact_time_s'] is not None:
            X[r['day']].append(feat(e,r['impact_time_s']-0.5)); Y[r['day']].append(1)
        else:
            for t0 in rng.uniform(0.3,2.6,4):
                X[r['day']].append(feat(e,t0)); Y[r['day']].append(0)
    Xtr,Ytr,Xte,Yte=np.array(X[1]),np.array(Y[1]),np.array(X[2]),np.array(Y[2])
    sc=StandardScaler().fit(Xtr)
    clf=SVC(kernel='rbf',C=10,gamma='scale',class_weight='balanced').fit(sc.transform(Xtr),Ytr)
    p=clf.predict(sc.transform(Xte))
    tpr=(p[Yte==1]==1).mean(); tnr=(p[Yte==0]==0).mean()
    print(ds.split('/')[-1], 'train',len(Ytr),'test',len(Yte),'TPR %.3f TNR %.3f acc %.3f'%(tpr,tnr,(p==Yte).mean()))
