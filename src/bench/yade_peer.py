# The YADE peer of `bpmcal bench` (compression group): the same disk packing
# (bpmcal's, written by `export --format yade`) as spheres in the plane
# z = 0 with z translation and x, y rotations blocked, JCFpm bonds made at a
# bonding step of zero length with interaction detection factor 1 (bpmcal's
# tol 0: the same pairs), walls as platens, Cundall damping 0.7, the top
# wall moving down at VEL; STEPS time steps of 0.5 PWaveTimeStep. Prints one
# line `RESULT {json}` with the time-stepping loop's wall time.
#
#   yade -n -jTHREADS -x yade_peer.py SPHERES STEPS VEL
import json
import math
import sys
import time

from yade import utils, ymport

spheres, steps, vel = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
E = 30e9
rock = O.materials.append(JCFpmMat(young=E, poisson=0.3, density=2500.0, frictionAngle=math.radians(30.0),
                                   tensileStrength=3e6, cohesion=3e6))
platen = O.materials.append(FrictMat(young=E, poisson=0.3, density=2500.0, frictionAngle=0.0))
ids = O.bodies.append(ymport.text(spheres, material=rock))
for i in ids:
    O.bodies[i].state.blockedDOFs = 'zXY'
lo = min(O.bodies[i].state.pos[1] - O.bodies[i].shape.radius for i in ids)
hi = max(O.bodies[i].state.pos[1] + O.bodies[i].shape.radius for i in ids)
bottom = O.bodies.append(utils.wall((0, lo, 0), axis=1, material=platen))
top = O.bodies.append(utils.wall((0, hi, 0), axis=1, material=platen))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=1.0), Ig2_Wall_Sphere_ScGeom()],
                    [Ip2_FrictMat_FrictMat_FrictPhys(), Ip2_JCFpmMat_JCFpmMat_JCFpmPhys(cohesiveTresholdIteration=1)],
                    [Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM(neverErase=True), Law2_ScGeom_FrictPhys_CundallStrack()]),
    NewtonIntegrator(damping=0.7),
]
dt = 0.5 * utils.PWaveTimeStep()
O.dt = 0.0
O.run(1, True)  # the bonding step: no motion
O.dt = dt
bonds = sum(1 for I in O.interactions if I.isReal and isinstance(I.phys, JCFpmPhys) and I.phys.isCohesive)
O.bodies[top].state.vel = Vector3(0, -vel, 0)
t0 = time.time()
O.run(steps, True)
wall = time.time() - t0
print('RESULT ' + json.dumps(dict(steps=steps, wall_s=wall, bonds=bonds, particles=len(ids), threads=O.numThreads, dt=dt,
                                  load=open('/proc/loadavg').read().split()[0])))
