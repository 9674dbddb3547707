// A stepped bar with a shoulder fillet (3D, a plate 1 thick in z): the wide
// part [0, 3] × [0, 2], the narrow part [3, 6] × [0.5, 1.5], fillets of
// radius 0.3 at the two re-entrant corners. Physical groups: "xmin" (held),
// "xmax" (pulled), "part" (the volume). Finer tetrahedra near the fillets.
// A box beside the fillet is a volume of its own (see below).
// Regenerate with:
//   gmsh -3 -format msh41 shaft_shoulder_3d.geo -o shaft_shoulder_3d.msh
SetFactory("OpenCASCADE");
r = 0.3;
Rectangle(1) = {0, 0, 0, 3, 2};
Rectangle(2) = {3 - r, 0.5, 0, 3 + r, 1};
s() = BooleanUnion{ Surface{1}; Delete; }{ Surface{2}; Delete; };
// fillet the two re-entrant corners (3, 0.5) and (3, 1.5) of the union
Disk(10) = {3 + r, 0.5 - r, 0, r};
Disk(11) = {3 + r, 1.5 + r, 0, r};
Rectangle(12) = {3, 0.5 - r, 0, r, r};
Rectangle(13) = {3, 1.5, 0, r, r};
f1() = BooleanDifference{ Surface{12}; Delete; }{ Surface{10}; Delete; };
f2() = BooleanDifference{ Surface{13}; Delete; }{ Surface{11}; Delete; };
t() = BooleanUnion{ Surface{s()}; Delete; }{ Surface{f1(), f2()}; Delete; };
v() = Extrude {0, 0, 1} { Surface{t()}; };
// the meshfree region of crack_shaft_shoulder_3d.toml, embedded so that its
// faces are mesh faces (the overlap is then whole cells, as on a box mesh)
Box(100) = {3.35, 0.55, 0.05, 0.9, 0.9, 0.9};
w() = BooleanFragments{ Volume{v(1)}; Delete; }{ Volume{100}; Delete; };
eps = 1e-6;
Physical Volume("part") = {w()};
Physical Surface("xmin") = Surface In BoundingBox{-eps, -eps, -eps, eps, 2 + eps, 1 + eps};
Physical Surface("xmax") = Surface In BoundingBox{6 - eps, -eps, -eps, 6 + eps, 2 + eps, 1 + eps};
Mesh.CharacteristicLengthMax = 0.15;
Mesh.MeshSizeFromCurvature = 12;
