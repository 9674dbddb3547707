#include <petscksp.h>
#include <petscviewerhdf5.h>
