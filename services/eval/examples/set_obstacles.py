"""Which obstacle sets a hard step, on the rows of `set_dump` (obstacle-labelled V_t): per step
the visible obstacle with the largest 95 % need, and how many served components sit within 0.5 m
of its samples ("owns"). Prints each class's share of the steps and of the hard steps (need
above the 97.5 % quantile of all steps).

    python3 set_obstacles.py sets.csv
"""
import numpy as np, sys, collections
TAU=5.991464547107979
C=collections.defaultdict(list); P=collections.defaultdict(list); F={}
for line in open(sys.argv[1]):
    f=line.rstrip().split(',')
    key=(int(f[1]),int(f[2]))
    if f[0]=='C': C[key].append([float(x) for x in f[3:]])
    elif f[0]=='P': P[key].append([float(f[3]),float(f[4]),int(f[5])])
    elif f[0]=='F': F[key]=float(f[3])
rec=[]
for key in F:
    if key not in C or key not in P: continue
    c=np.array(C[key]); p=np.array(P[key])
    mu=c[:,2:4]; S=np.stack([np.stack([c[:,4],c[:,5]],1),np.stack([c[:,5],c[:,6]],1)],1)
    inv=np.linalg.inv(S); dx=p[:,None,:2]-mu[None]
    d2=np.einsum('pki,kij,pkj->pk',dx,inv,dx)/TAU
    need=d2.min(1); step95=np.quantile(need,0.95)
    obs=p[:,2].astype(int)
    worst=None
    for o in np.unique(obs):
        sel=obs==o; po=p[sel,:2]
        own=[k for k in range(len(mu)) if np.min(np.linalg.norm(po-mu[k],axis=1))<0.5]
        n95=np.quantile(need[sel],0.95)
        if worst is None or n95>worst[0]: worst=(n95,len(own),sel.mean())
    rec.append((key[0],step95,len(np.unique(obs)),worst[1],worst[2],len(mu)))
r=np.array(rec); q=np.quantile(r[:,1],0.975); hard=r[:,1]>q
print("steps",len(r),"q97.5 %.2f"%q)
for nv in (1,2):
  for own in (0,1,2):
    sel=(r[:,2]==nv)&(np.minimum(r[:,3],2)==own)
    if sel.sum(): print("visible %d, worst obstacle owns %d comps: steps %.3f, hard %.3f, median need %.2f"%(nv,own,sel.mean(),(sel&hard).sum()/hard.sum(),np.median(r[sel,1])))
