// A thick quarter plate (10 × 10 × 1) with a hole of radius 1, tetrahedra,
// for a 3D Kirsch problem. Regenerate with:
//   gmsh -3 -format msh41 plate_hole_3d.geo -o plate_hole_3d.msh
SetFactory("OpenCASCADE");
Box(1) = {0, 0, 0, 10, 10, 1};
Cylinder(2) = {0, 0, -0.1, 0, 0, 1.2, 1};
BooleanDifference(3) = { Volume{1}; Delete; }{ Volume{2}; Delete; };
Mesh.CharacteristicLengthMax = 1.2;
Mesh.CharacteristicLengthMin = 0.15;
eps = 1e-3;
left[] = Surface In BoundingBox{-eps, -eps, -eps, eps, 10 + eps, 1 + eps};
bottom[] = Surface In BoundingBox{-eps, -eps, -eps, 10 + eps, eps, 1 + eps};
right[] = Surface In BoundingBox{10 - eps, -eps, -eps, 10 + eps, 10 + eps, 1 + eps};
top[] = Surface In BoundingBox{-eps, 10 - eps, -eps, 10 + eps, 10 + eps, 1 + eps};
back[] = Surface In BoundingBox{-eps, -eps, -eps, 10 + eps, 10 + eps, eps};
front[] = Surface In BoundingBox{-eps, -eps, 1 - eps, 10 + eps, 10 + eps, 1 + eps};
hole[] = Surface In BoundingBox{-eps, -eps, -eps, 1 + eps, 1 + eps, 1 + eps};
Physical Surface("left") = {left[]};
Physical Surface("bottom") = {bottom[]};
Physical Surface("right") = {right[]};
Physical Surface("top") = {top[]};
Physical Surface("back") = {back[]};
Physical Surface("front") = {front[]};
Physical Surface("hole") = {hole[]};
Physical Volume("plate") = {3};
MeshSize{ PointsOf{ Surface{hole[]}; } } = 0.15;
