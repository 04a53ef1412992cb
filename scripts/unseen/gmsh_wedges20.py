#!/usr/bin/python3
# A box cut by two slabs that cross at 20 degrees (thin material wedges along their crossing line).
import sys, math, gmsh
gmsh.initialize(); gmsh.option.setNumber("General.Terminal", 0)
occ = gmsh.model.occ
gmsh.model.add("wedges20")
box = occ.addBox(0, 0, 0, 1, 1, 0.6)
a = occ.addBox(-1, 0.42, -1, 3, 0.14, 3)
occ.rotate([(3, a)], 0.5, 0.5, 0.3, 1, 0, 0, math.radians(10))
b = occ.addBox(-1, 0.42, -1, 3, 0.14, 3)
occ.rotate([(3, b)], 0.5, 0.5, 0.3, 1, 0, 0, math.radians(-10))
occ.fragment([(3, box)], [(3, a), (3, b)])
occ.synchronize()
out = [(d, t) for d, t in gmsh.model.getEntities(3)
       if (lambda bb: bb[0] < -0.01 or bb[1] < -0.01 or bb[2] < -0.01 or bb[3] > 1.01 or bb[4] > 1.01 or bb[5] > 0.61)(gmsh.model.getBoundingBox(d, t))]
occ.remove(out, recursive=True)
occ.synchronize()
for i, (d, t) in enumerate(gmsh.model.getEntities(3)):
    gmsh.model.addPhysicalGroup(3, [t], i + 1)
gmsh.option.setNumber("Mesh.MeshSizeMax", 0.05); gmsh.option.setNumber("Mesh.MeshSizeMin", 0.025)
gmsh.option.setNumber("Mesh.Optimize", 0); gmsh.option.setNumber("Mesh.Algorithm3D", 1)
gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
gmsh.model.mesh.generate(3); gmsh.write(sys.argv[1]); gmsh.finalize()
