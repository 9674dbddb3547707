// A quarter ring, inner radius 1, outer radius 2, for a thick cylinder under
// internal pressure on an elastic foundation (fe_ring_foundation_2d.toml).
// Physical curves: "inner", "outer", "left" (x = 0), "bottom" (y = 0).
// Regenerate with:
//   gmsh -2 -format msh41 ring_2d.geo -o ring_2d.msh
h = 0.05;
Point(1) = {0, 0, 0, h};
Point(2) = {1, 0, 0, h};
Point(3) = {2, 0, 0, h};
Point(4) = {0, 2, 0, h};
Point(5) = {0, 1, 0, h};
Line(1) = {2, 3};
Circle(2) = {3, 1, 4};
Line(3) = {4, 5};
Circle(4) = {5, 1, 2};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
Physical Curve("bottom") = {1};
Physical Curve("outer") = {2};
Physical Curve("left") = {3};
Physical Curve("inner") = {4};
Physical Surface("ring") = {1};
