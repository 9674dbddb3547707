// A bar 2 × 0.2 × 0.2 of two volumes, steel (0 ≤ x ≤ 1) and aluminium
// (1 ≤ x ≤ 2), sharing the face x = 1, unstructured tetrahedra.
// Regenerate with:
//   gmsh -3 -format msh41 bar_two_materials_3d.geo -o bar_two_materials_3d.msh
SetFactory("OpenCASCADE");
h = 0.07;
Box(1) = {0, 0, 0, 1, 0.2, 0.2};
Box(2) = {1, 0, 0, 1, 0.2, 0.2};
v() = BooleanFragments{ Volume{1}; Delete; }{ Volume{2}; Delete; };
Mesh.CharacteristicLengthMax = h;
eps = 1e-6;
Physical Volume("steel") = {v(0)};
Physical Volume("aluminium") = {v(1)};
Physical Surface("xmin") = Surface In BoundingBox{-eps, -eps, -eps, eps, 0.2 + eps, 0.2 + eps};
Physical Surface("xmax") = Surface In BoundingBox{2 - eps, -eps, -eps, 2 + eps, 0.2 + eps, 0.2 + eps};
