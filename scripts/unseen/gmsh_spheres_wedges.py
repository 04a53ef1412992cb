#!/usr/bin/python3
# Two unseen multi-material meshes made with gmsh's OpenCASCADE kernel (no optimization).
import sys, math, gmsh

def finish(path, size):
    occ = gmsh.model.occ
    occ.synchronize()
    for i, (dim, tag) in enumerate(gmsh.model.getEntities(3)):
        gmsh.model.addPhysicalGroup(3, [tag], i + 1)
    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeMin", size * 0.5)
    gmsh.option.setNumber("Mesh.Optimize", 0)
    gmsh.option.setNumber("Mesh.Algorithm3D", 1)
    gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
    gmsh.model.mesh.generate(3)
    gmsh.write(path)

gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
occ = gmsh.model.occ
gmsh.model.add("spheres")
box = occ.addBox(0, 0, 0, 1, 1, 1)
s1 = occ.addSphere(0.3, 0.3, 0.35, 0.2)
s2 = occ.addSphere(0.68, 0.62, 0.6, 0.25)
s3 = occ.addSphere(0.3, 0.72, 0.7, 0.16)
cyl = occ.addCylinder(0.1, 0.5, 0.15, 0.8, 0.0, 0.1, 0.09)
occ.fragment([(3, box)], [(3, s1), (3, s2), (3, s3), (3, cyl)])
finish(sys.argv[1] + "/gmsh_spheres.msh", 0.06)
gmsh.model.remove()
gmsh.model.add("wedges")
box = occ.addBox(0, 0, 0, 1, 1, 0.6)
a = occ.addBox(-0.5, 0.35, -0.5, 2, 0.12, 2)
occ.rotate([(3, a)], 0.5, 0.4, 0.3, 1, 0, 0, math.radians(14))
b = occ.addBox(0.45, -0.5, -0.5, 0.15, 2, 2)
occ.rotate([(3, b)], 0.5, 0.5, 0.3, 0, 1, 0, math.radians(-20))
occ.fragment([(3, box)], [(3, a), (3, b)])
occ.synchronize()
keep = []
for dim, tag in gmsh.model.getEntities(3):
    xmin, ymin, zmin, xmax, ymax, zmax = gmsh.model.getBoundingBox(3, tag)
    if xmin < -0.01 or ymin < -0.01 or zmin < -0.01 or xmax > 1.01 or ymax > 1.01 or zmax > 0.61:
        keep.append((dim, tag))
occ.remove(keep, recursive=True)
finish(sys.argv[1] + "/gmsh_wedges.msh", 0.05)
gmsh.finalize()
