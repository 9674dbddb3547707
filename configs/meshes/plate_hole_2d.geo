// Quarter of a square plate (side 2L = 20) with a central hole of radius 1,
// for the Kirsch problem. Regenerate with:
//   gmsh -2 -format msh41 plate_hole_2d.geo -o plate_hole_2d.msh
L = 10; a = 1;
h_far = 1.0; h_hole = 0.04;
Point(1) = {a, 0, 0, h_hole};
Point(2) = {L, 0, 0, h_far};
Point(3) = {L, L, 0, h_far};
Point(4) = {0, L, 0, h_far};
Point(5) = {0, a, 0, h_hole};
Point(6) = {0, 0, 0, h_hole};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 5};
Circle(5) = {5, 6, 1};
Curve Loop(1) = {1, 2, 3, 4, 5};
Plane Surface(1) = {1};
Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("top") = {3};
Physical Curve("left") = {4};
Physical Curve("hole") = {5};
Physical Surface("plate") = {1};
