#pragma once
// Per-frame particle output: one self-contained HDF5 file per frame
// (out_dir/frames/frame_NNNNNN.h5) plus an XDMF index (out_dir/frames.xdmf) so ParaView
// opens the whole sequence. Plain C++17 + the serial HDF5 C API, so tools and tests can
// use it without the solver.
//
// Crash safety: every file is written under a ".tmp" name and renamed into place only
// once complete, so a crash or error never leaves a truncated frame or index under its
// final name, and no frame depends on another.
#include <cstddef>
#include <map>
#include <mpi.h>
#include <string>
#include <vector>

namespace ipg {

// Non-owning view of one frame's host particle arrays. Every pointer must be non-null
// when count > 0.
struct FrameData {
  std::size_t count = 0;          // number of particles
  double time = 0.0;              // simulation time [s]
  int frame_index = 0;            // >= 0; names the file frame_NNNNNN.h5
  const double* x = nullptr;      // count x 3, row-major
  const double* v = nullptr;      // count x 3
  const double* F = nullptr;      // count x 3 x 3, row-major
  const double* cov = nullptr;    // count x 3 x 3
  const double* mass = nullptr;   // count
  const double* volume = nullptr; // count
  const int* material = nullptr;  // count
};

class FrameWriter {
public:
  explicit FrameWriter(std::string out_dir, bool write_xdmf = true);

  // Writes frame_NNNNNN.h5 (datasets x, v, F, cov, mass, volume, material; root
  // attribute "time"), then rewrites frames.xdmf listing every frame written so far.
  // Writing an index again replaces that frame. Throws std::invalid_argument for bad
  // input and std::runtime_error (naming file and dataset) for I/O failures; on failure
  // the previous files stay as they were.
  void write(const FrameData& frame);

  // The same frame written by every rank of `comm` together (collective; every rank
  // needs a FrameWriter on the same out_dir): each rank's `local` particles go to rows
  // `ids` (local.count of them) of a file of `total` rows, through HDF5's MPI-IO driver,
  // under a temporary name that the lowest rank renames into place once every rank's
  // part is written (and fsynced). The file holds the same datasets and values as
  // write()'s. Only the writer with `write_xdmf` updates the index. On failure on any
  // rank every rank throws (the lowest rank's message naming what failed) and the
  // temporary is removed.
  void write_parallel(MPI_Comm comm, const FrameData& local, const int* ids, std::size_t total);

  // Takes frames 0..last_index already in out_dir/frames (a resumed run's earlier
  // output) into the XDMF index, reading only their times and particle counts.
  // Throws std::runtime_error when one of them cannot be read.
  void adopt_existing(int last_index);

  // Paths of the frame files written so far, in frame-index order.
  const std::vector<std::string>& files() const { return files_; }

private:
  struct FrameRecord {
    std::string file_name; // relative to out_dir/frames
    double time;
    std::size_t count;
  };

  void rewrite_xdmf() const;
  void record(const FrameData& frame, std::size_t count);

  std::string out_dir_;
  bool write_xdmf_;
  std::map<int, FrameRecord> frames_; // keyed by frame index, so output is ordered
  std::vector<std::string> files_;
};

// One frame read back from disk (for tests and tools). Arrays are laid out as in
// FrameData; count is mass.size().
struct FrameRead {
  double time = 0.0;
  std::vector<double> x, v, F, cov, mass, volume;
  std::vector<int> material;
};

// Reads a file written by FrameWriter. Throws std::runtime_error naming the file and
// dataset if it is missing, unreadable or shaped wrongly.
FrameRead read_frame(const std::string& path);

} // namespace ipg
