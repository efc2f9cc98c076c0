// `mpirun -np N dtofsim sweep ...`: the sweep across MPI ranks (OpenMPI's C
// API, built with DTOFSIM_MPI). Rank 0 runs the sweep as a local one would,
// its own -j workers included, and hands points out to the other ranks as
// they ask; each rank runs its points in its own -j forked workers (which
// never call MPI) into a local temporary directory and sends the files'
// bytes back, so no shared file system is needed (docs/sweeps.md). MPI is
// initialised only under mpirun (OMPI_COMM_WORLD_SIZE set): a plain dtofsim
// pays nothing but the link.
#pragma once

#include "sweep.hpp"

namespace dtof::tb::mpi {

// The number of ranks mpirun started (OMPI_COMM_WORLD_SIZE), 0 outside mpirun.
int world_size();

// The sweep, on every rank; returns the exit code. A failure anywhere ends
// every rank (MPI_Abort) after rank 0 printed it.
int sweep(SweepOptions options);

}  // namespace dtof::tb::mpi
