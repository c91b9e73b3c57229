#!/usr/bin/env python3
"""Which per-frame counts reproduce the paper's score tables (issue 13).

The paper (Ferrante, Gilles, Parameswaran) prints F1, FDR, PPV, ACC and FNR under its figures 9-12.
Every FNR is k/(frames - 1), so the tables are per-frame rates averaged over the flow fields. This
script searches, for each printed row, every composition of one-car frames -- perfect (TP 1),
TP 1 + 1..3 FP, missed without prediction, missed with a wrong prediction counted as a miss
(TP 0, FP 1, FN 1), and a wrong prediction counted as no miss (TP 0, FP >= 1, FN 0) -- under
the rule that a 0/0 ratio takes its best value (FDR 0, PPV 1, FNR 0), and prints the compositions
whose means round to the printed figures. No row needs "missed with a wrong prediction", and all but
Courtyard4 V_c are reproduced; see crates/shimmer/src/metrics/paper.rs, whose test
`table_means_reproduce_the_papers_tables` checks six of them. Pure Python, about a minute:

    python3 bench/paper_tables.py
"""
rows = {
 'C2 uC': (112, [0.7351,0.1920,0.8080,0.7188,0.0893]),
 'C2 uW': (112, [0.3601,0.4911,0.5089,0.3571,0.1518]),
 'C2 Vc': (112, [0.4408,0.6138,0.3862,0.3772,0.0089]),
 'C4 uC': (99, [0.5926,0.1414,0.8586,0.5859,0.2727]),
 'C4 uW': (99, [0.3973,0.2475,0.7525,0.3889,0.3636]),
 'C4 Vc': (99, [0.4471,0.5047,0.4953,0.3741,0.1212]),
 'F1 uC': (99, [0.7374,0.1818,0.8182,0.7374,0.0808]),
 'F1 uW': (99, [0.2862,0.5000,0.5000,0.2778,0.2222]),
 'F1 Vc': (99, [0.4158,0.5404,0.4596,0.3990,0.0606]),
}
tol=0.00005+1e-9
for name,(n,t) in rows.items():
    f1,fdr,ppv,acc,fnr=t
    sols=[]
    for a in range(n+1):
      for b in range(n+1-a):
        for c in range(n+1-a-b):
          for d in range(n+1-a-b-c):  # TP + 3FP
            F=(a+2*b/3+c/2+2*d/5)/n; A=(a+b/2+c/3+d/4)/n
            if abs(F-f1)>tol or abs(A-acc)>tol: continue
            base=a+b/2+c/3+d/4
            for m0 in range(n+1-a-b-c-d):
              if abs((base+m0)/n-ppv)>tol: continue
              for fnfr in range(m0, n+1-a-b-c-d):
                if abs(fnfr/n-fnr)>tol: continue
                m1=fnfr-m0
                z=n-a-b-c-d-m0-m1
                if z<0: continue
                D=(b/2+2*c/3+3*d/4+m1+z)/n
                if abs(D-fdr)<=tol: sols.append(dict(perfect=a,tp1fp=b,tp2fp=c,tp3fp=d,miss_nopred=m0,miss_fp=m1,notruth_fp=z))
    print(name, len(sols), sols[:4])
