#!/usr/bin/env python3
# Usage: perturb_stacks.py IN_POSES.csv OUT_POSES.csv   (seed 16; docs/ANALYSIS.md, issue 16 measurement)
# Perturbed dense stacks: the columns of a claydem stacks scene (initial_poses.csv), each platelet tilted by up to
# 0.5 deg about a random in-plane axis, shifted sideways by up to 0.2 um, FF gaps random in [0.001, 0.003] um
# (zero-sum per column so the periodic column closes). Overlaps are not removed: an analysis test, not a state.
import math, random, sys
src, dst = sys.argv[1], sys.argv[2]
random.seed(16)
box, rows = None, []
for line in open(src):
    if line.startswith('# box'): box = line
    elif line[0].isdigit() or line[0] == '-': rows.append([float(v) for v in line.split(',')])
th = 0.04
cols = {}
for r in rows: cols.setdefault((round(r[1], 6), round(r[2], 6)), []).append(r)
def qmul(a, b):
    w1, x1, y1, z1 = a; w2, x2, y2, z2 = b
    return (w1*w2-x1*x2-y1*y2-z1*z2, w1*x2+x1*w2+y1*z2-z1*y2, w1*y2-x1*z2+y1*w2+z1*x2, w1*z2+x1*y2-y1*x2+z1*w2)
out = [box.rstrip('\n'), 'id,x,y,z,qw,qx,qy,qz']
for key, col in cols.items():
    col.sort(key=lambda r: r[3])
    n = len(col)
    dg = [random.uniform(-0.001, 0.001) for _ in range(n)]
    m = sum(dg) / n
    dg = [g - m for g in dg]
    z = col[0][3]
    for k, r in enumerate(col):
        a = random.uniform(0, 2 * math.pi); tilt = math.radians(random.uniform(0, 0.5))
        q = qmul((math.cos(tilt / 2), math.sin(tilt / 2) * math.cos(a), math.sin(tilt / 2) * math.sin(a), 0.0), tuple(r[4:8]))
        rr = 0.2 * math.sqrt(random.random()); b = random.uniform(0, 2 * math.pi)
        out.append('%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g' % (int(r[0]), r[1] + rr * math.cos(b), r[2] + rr * math.sin(b), z, *q))
        z += th + 0.002 + dg[k]
open(dst, 'w').write('\n'.join(out) + '\n')
print(len(out) - 2, 'platelets in', len(cols), 'columns ->', dst)
