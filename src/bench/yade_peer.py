# The YADE peer of `bpmcal bench` (compression group): the same disk packing
# (bpmcal's, written by `export --format yade`) as spheres in the plane
# z = 0 with z translation and x, y rotations blocked, JCFpm bonds made at a
# bonding step of zero length with interaction detection factor 1 (bpmcal's
# tol 0: the same pairs), Cundall damping 0.7, and bpmcal's platens: the
# spheres bpmcal flags as touching the top and bottom edges (file PLATENS:
# a line of top ids, a line of bottom ids) have their y velocity prescribed,
# -VEL at the top and 0 at the bottom, from step 0, x and the in-plane
# rotation free. (Walls would touch one sphere of a random packing's rough
# edge at first and take tens of micrometres to seat: a different test.)
# STEPS time steps of 0.5 PWaveTimeStep. Prints one line `RESULT {json}`
# with the time-stepping loop's wall time.
#
#   yade -n -jTHREADS -x yade_peer.py SPHERES PLATENS STEPS VEL [topeak W T H]
#
# `topeak`: run until bpmcal's stop rule holds (a bond has broken, the strain
# is past the strain at peak, and the top stress is below 0.5 x peak),
# checked every 100 steps, STEPS at most; the stress is the y force on the
# top platen spheres over W * T (bpmcal's specimen width and section
# thickness 2 r_mean, m), the strain the platen's travel over H (bpmcal's
# specimen height, m). The RESULT line then also holds the peak stress, the strain at
# peak and the tensile and shear breaks.
import json
import math
import sys
import time

from yade import utils, ymport

spheres, platens, steps, vel = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
topeak = len(sys.argv) > 5 and sys.argv[5] == 'topeak'
W, T, H = (float(a) for a in sys.argv[6:9]) if topeak else (1.0, 1.0, 1.0)
E = 30e9
rock = O.materials.append(JCFpmMat(young=E, poisson=0.3, density=2500.0, frictionAngle=math.radians(30.0),
                                   tensileStrength=3e6, cohesion=3e6))
ids = O.bodies.append(ymport.text(spheres, material=rock))
for i in ids:
    O.bodies[i].state.blockedDOFs = 'zXY'
with open(platens) as f:
    top_ids, bottom_ids = ([ids[int(k)] for k in line.split()] for line in f.read().split('\n')[:2])
for i in top_ids + bottom_ids:
    O.bodies[i].state.blockedDOFs = 'yzXY'
y0 = O.bodies[top_ids[0]].state.pos[1]
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=1.0)],
                    [Ip2_FrictMat_FrictMat_FrictPhys(), Ip2_JCFpmMat_JCFpmMat_JCFpmPhys(cohesiveTresholdIteration=1)],
                    [Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM(neverErase=True, label='lawc'), Law2_ScGeom_FrictPhys_CundallStrack()]),
    NewtonIntegrator(damping=0.7),
]
state = dict(peak=0.0, peak_strain=0.0, stopped=False)


def check():
    strain = (y0 - O.bodies[top_ids[0]].state.pos[1]) / H
    # compression positive: the specimen pushes the top platen up
    stress = sum(O.forces.f(i)[1] for i in top_ids) / (W * T)
    if stress > state['peak']:
        state['peak'], state['peak_strain'] = stress, strain
    breaks = lawc.nbTensCracks + lawc.nbShearCracks
    if breaks > 0 and strain > state['peak_strain'] and stress < 0.5 * state['peak']:
        state['stopped'] = True
        O.pause()


if topeak:
    O.engines = O.engines + [PyRunner(iterPeriod=100, command='check()')]
dt = 0.5 * utils.PWaveTimeStep()
O.dt = 0.0
O.run(1, True)  # the bonding step: no motion
O.dt = dt
bonds = sum(1 for I in O.interactions if I.isReal and isinstance(I.phys, JCFpmPhys) and I.phys.isCohesive)
for i in top_ids:
    O.bodies[i].state.vel = Vector3(0, -vel, 0)
t0 = time.time()
O.run(steps, True)
wall = time.time() - t0
out = dict(steps=O.iter - 1, wall_s=wall, bonds=bonds, particles=len(ids), threads=O.numThreads, dt=dt,
           load=open('/proc/loadavg').read().split()[0])
if topeak:
    out.update(peak_stress=state['peak'], peak_strain=state['peak_strain'], stopped=state['stopped'],
               tensile_breaks=lawc.nbTensCracks, shear_breaks=lawc.nbShearCracks)
print('RESULT ' + json.dumps(out))
