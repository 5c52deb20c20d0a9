#include "solvers/domain_decomposition.hpp"
#include "kernels/particle_exchange.hpp"
#include <Teuchos_DefaultMpiComm.hpp>
#include <Tpetra_Export.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace ipg {
namespace {

using NodeMap = Tpetra::Map<>;
using NodeValues = Tpetra::MultiVector<double>;
using NodeExport = Tpetra::Export<>;
using GlobalNode = NodeMap::global_ordinal_type;

constexpr double kImbalanceToRepartition = 0.2; // the 20 % drift
constexpr int kStepsBetweenBalanceAttempts = 10;

// MPI counts and displacements are int: refuse what would overflow them.
int mpi_count(long long n, const char* what) {
  if (n > std::numeric_limits<int>::max())
    throw std::runtime_error(std::string("domain decomposition: ") + what + " of " + std::to_string(n) +
                             " values exceeds MPI's int counts");
  return static_cast<int>(n);
}

std::vector<int> displacements(const std::vector<int>& counts) {
  std::vector<int> at(counts.size() + 1, 0);
  for (std::size_t r = 0; r < counts.size(); ++r)
    at[r + 1] = mpi_count(static_cast<long long>(at[r]) + counts[r], "a message");
  return at;
}

// Node fields at `nodes` into the columns of `values` (scalars first, then the vectors'
// components, then the tensors'), or back from them.
template <class Values>
void copy_shared_nodes(const Values& values, const DeviceView<int*>& nodes, const SharedFields& fields,
                       bool into_values) {
  const int count = static_cast<int>(nodes.extent(0));
  int column = 0;
  // One field's `width` components, as field_value(node, component) references.
  const auto copy = [&](int width, const auto& field_value) {
    const int c = column;
    column += width;
    Kokkos::parallel_for(
        "ipg::copy_shared_nodes", Kokkos::RangePolicy<ExecSpace>(0, count), KOKKOS_LAMBDA(const int i) {
          for (int d = 0; d < width; ++d)
            if (into_values)
              values(i, c + d) = field_value(nodes(i), d);
            else
              field_value(nodes(i), d) = values(i, c + d);
        });
  };
  for (const auto& field : fields.scalars)
    copy(
        1, KOKKOS_LAMBDA(int node, int)->double& { return field(node); });
  for (const auto& field : fields.vectors)
    copy(
        3, KOKKOS_LAMBDA(int node, int d)->double& { return field(node, d); });
  for (const auto& field : fields.tensors)
    copy(
        9, KOKKOS_LAMBDA(int node, int d)->double& { return field(node, d / 3, d % 3); });
}

} // namespace

// The nodes of the current layout that another rank may also hold (the three node
// planes at each slab edge), their overlapping map, the one-to-one map Tpetra picks
// owners with, and the Export between them.
struct DomainDecomposition::SharedNodes {
  long long layout_version = -1;
  DeviceView<int*> nodes; // local node ids
  Teuchos::RCP<const NodeMap> overlap, owned;
  Teuchos::RCP<const NodeExport> exporter;
  Teuchos::RCP<NodeValues> overlap_values, owned_values;
};

DomainDecomposition::DomainDecomposition(MPI_Comm comm, const Grid& grid, Particles& particles,
                                         std::vector<MaterialRange>& materials, const std::string& method)
    : comm_(comm), method_(method), shared_(std::make_unique<SharedNodes>()) {
  if (method_ != "slabs" && method_ != "bisection")
    throw std::invalid_argument("decomposition: unknown method '" + method_ + "' (valid: slabs, bisection)");
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  set_boxes(cut(grid, particles));
  migrate(grid, particles, materials);
  traffic_ = Traffic{}; // the set-up's distribution is not migration
  steps_since_balance_attempt_ = 0;
}

DomainDecomposition::~DomainDecomposition() = default;

int DomainDecomposition::owner_of_cell(const int cell[3]) const {
  for (int r = 0; r < size_; ++r)
    if (boxes_[r].contains(cell)) return r;
  return 0;
}

std::vector<long long> DomainDecomposition::global_layers(const Grid& grid, const Particles& particles, int axis,
                                                          const CellBox* within) const {
  std::vector<long long> per_layer = particles_per_layer(grid, particles, axis, within);
  MPI_Allreduce(MPI_IN_PLACE, per_layer.data(), static_cast<int>(per_layer.size()), MPI_LONG_LONG, MPI_SUM, comm_);
  return per_layer;
}

std::vector<CellBox> DomainDecomposition::cut(const Grid& grid, const Particles& particles) const {
  if (method_ == "slabs") return slabs(global_layers(grid, particles, 0, nullptr));
  CellBox whole;
  for (int a = 0; a < 3; ++a)
    whole.hi[a] = grid.n;
  std::vector<CellBox> boxes(size_);
  bisect(grid, particles, whole, 0, size_, boxes);
  return boxes;
}

std::vector<CellBox> DomainDecomposition::slabs(const std::vector<long long>& per_layer) const {
  const int layers = static_cast<int>(per_layer.size());
  const long long total = std::accumulate(per_layer.begin(), per_layer.end(), 0LL);
  std::vector<int> first_layer(size_ + 1, layers);
  first_layer[0] = 0;
  // Slab r ends at the layer edge whose particle count before it is nearest r / size
  // of the total.
  long long before = 0;
  int layer = 0;
  for (int r = 1; r < size_; ++r) {
    const double target = static_cast<double>(total) * r / size_;
    while (layer < layers && before + per_layer[layer] <= target)
      before += per_layer[layer++];
    if (layer < layers && std::abs(before + per_layer[layer] - target) < std::abs(before - target))
      before += per_layer[layer++];
    first_layer[r] = std::max(layer, first_layer[r - 1]);
  }
  std::vector<CellBox> boxes(size_);
  for (int r = 0; r < size_; ++r) {
    for (int a = 0; a < 3; ++a)
      boxes[r].hi[a] = layers;
    boxes[r].lo[0] = first_layer[r];
    boxes[r].hi[0] = first_layer[r + 1];
  }
  return boxes;
}

// Ranks [first_rank, first_rank + ranks) share `box`: split it across the axis along
// which its particles spread over the most cell layers, at the layer edge that leaves
// the nearest to ranks_left / ranks of them on the low side (every box keeping at least
// one layer), and recurse.
void DomainDecomposition::bisect(const Grid& grid, const Particles& particles, const CellBox& box, int first_rank,
                                 int ranks, std::vector<CellBox>& boxes) const {
  if (ranks == 1) {
    boxes[first_rank] = box;
    return;
  }
  int axis = 0, widest = -1;
  std::vector<long long> per_layer;
  for (int a = 0; a < 3; ++a) {
    if (box.hi[a] - box.lo[a] < 2) continue; // cannot be split along a
    std::vector<long long> along = global_layers(grid, particles, a, &box);
    int first = box.hi[a], last = box.lo[a] - 1;
    for (int l = box.lo[a]; l < box.hi[a]; ++l)
      if (along[l] > 0) first = std::min(first, l), last = l;
    if (last - first > widest) widest = last - first, axis = a, per_layer = std::move(along);
  }
  if (per_layer.empty()) per_layer = global_layers(grid, particles, axis, &box);
  const int lo = box.lo[axis], hi = box.hi[axis];
  const int left = ranks / 2;
  long long total = 0;
  for (int l = lo; l < hi; ++l)
    total += per_layer[l];
  const double target = static_cast<double>(total) * left / ranks;
  int edge = lo + 1;
  long long before = per_layer[lo];
  double best = std::abs(static_cast<double>(before) - target);
  for (int e = lo + 2; e < hi; ++e) { // edges lo + 1 .. hi - 1
    before += per_layer[e - 1];
    const double miss = std::abs(static_cast<double>(before) - target);
    if (miss < best) best = miss, edge = e;
  }
  CellBox low = box, high = box;
  low.hi[axis] = high.lo[axis] = hi - lo >= 2 ? edge : hi;
  bisect(grid, particles, low, first_rank, left, boxes);
  bisect(grid, particles, high, first_rank + left, ranks - left, boxes);
}

void DomainDecomposition::set_boxes(const std::vector<CellBox>& boxes) {
  boxes_ = boxes;
  boxes_device_ = to_device(boxes, "domain.boxes");
}

std::vector<long long> DomainDecomposition::per_rank_counts(int local_count) const {
  long long mine = local_count;
  std::vector<long long> counts(size_);
  MPI_Allgather(&mine, 1, MPI_LONG_LONG, counts.data(), 1, MPI_LONG_LONG, comm_);
  return counts;
}

double DomainDecomposition::imbalance_of(const std::vector<long long>& per_rank) const {
  const double mean = std::accumulate(per_rank.begin(), per_rank.end(), 0.0) / size_;
  double worst = 0;
  for (long long c : per_rank)
    worst = std::max(worst, std::abs(static_cast<double>(c) - mean));
  return mean > 0 ? worst / mean : 0.0;
}

bool DomainDecomposition::migrate(const Grid& grid, Particles& particles, std::vector<MaterialRange>& materials) {
  if (size_ == 1) return false;
  // Re-cut the slabs when the counts drifted (not at every step: a body thinner than
  // the ranks' count of layers has no better cut).
  imbalance_ = imbalance_of(per_rank_counts(particles.count));
  if (imbalance_ > kImbalanceToRepartition && ++steps_since_balance_attempt_ >= kStepsBetweenBalanceAttempts) {
    steps_since_balance_attempt_ = 0;
    const std::vector<CellBox> boxes = cut(grid, particles);
    DeviceView<int*> would_go;
    std::vector<int> per_rank = particle_destinations(grid, particles, to_device(boxes, "domain.boxes"), would_go);
    MPI_Allreduce(MPI_IN_PLACE, per_rank.data(), size_, MPI_INT, MPI_SUM, comm_);
    if (imbalance_of(std::vector<long long>(per_rank.begin(), per_rank.end())) < imbalance_) {
      set_boxes(boxes);
      ++traffic_.repartitions;
    } // else no better cut exists
  }

  // Where each particle goes, and how many to each rank (this rank's own excluded).
  DeviceView<int*> destination;
  std::vector<int> send_particles = particle_destinations(grid, particles, boxes_device_, destination);
  send_particles[rank_] = 0;
  std::vector<int> receive_particles(size_, 0);
  MPI_Alltoall(send_particles.data(), 1, MPI_INT, receive_particles.data(), 1, MPI_INT, comm_);
  const int leaving = std::accumulate(send_particles.begin(), send_particles.end(), 0);
  const int arriving = std::accumulate(receive_particles.begin(), receive_particles.end(), 0);
  // The exchange is collective: skipped only when no rank sends anything.
  int moving = leaving + arriving;
  MPI_Allreduce(MPI_IN_PLACE, &moving, 1, MPI_INT, MPI_MAX, comm_);
  if (moving == 0) return false;

  // The leavers' rows, grouped by destination (in index order within one).
  const int width = particle_row_width(particles);
  const DeviceView<int*> rows = rows_leaving(destination, rank_, displacements(send_particles));
  DeviceView<double*> send_buffer(Kokkos::view_alloc(Kokkos::WithoutInitializing, "domain.send"),
                                  static_cast<std::size_t>(leaving) * width);
  pack_particle_rows(particles, rows, send_buffer);
  Kokkos::fence();
  std::vector<int> send_values(size_), receive_values(size_);
  for (int r = 0; r < size_; ++r) {
    send_values[r] = mpi_count(static_cast<long long>(send_particles[r]) * width, "a migration message");
    receive_values[r] = mpi_count(static_cast<long long>(receive_particles[r]) * width, "a migration message");
  }
  const std::vector<int> send_value_at = displacements(send_values),
                         receive_value_at = displacements(receive_values);
  DeviceView<double*> receive_buffer(Kokkos::view_alloc(Kokkos::WithoutInitializing, "domain.receive"),
                                     static_cast<std::size_t>(arriving) * width);
  MPI_Alltoallv(send_buffer.data(), send_values.data(), send_value_at.data(), MPI_DOUBLE, receive_buffer.data(),
                receive_values.data(), receive_value_at.data(), MPI_DOUBLE, comm_);
  if (leaving == 0 && arriving == 0) return false;
  traffic_.migrated_particles += leaving;
  traffic_.migration_bytes += static_cast<long long>(leaving) * width * static_cast<long long>(sizeof(double));

  // Stayers and arrivals, grouped by material again, in one pass.
  const Particles arrived = unpack_particle_rows(receive_buffer, arriving, particles);
  DeviceView<int*> keep, material;
  staying_and_arrived(particles, arrived, destination, rank_, keep, material);
  particles = pick_particles(particles, arrived, group_by_material(material, keep, materials));
  return true;
}

void DomainDecomposition::sum_shared_nodes(const Grid& grid, const SharedFields& fields) {
  if (size_ == 1) return;
  SharedNodes& s = *shared_;
  // Maps are collective: rebuild on every rank when any rank's layout changed.
  int changed = grid.layout_version != s.layout_version ? 1 : 0;
  MPI_Allreduce(MPI_IN_PLACE, &changed, 1, MPI_INT, MPI_MAX, comm_);
  const std::size_t columns = fields.scalars.size() + 3 * fields.vectors.size() + 9 * fields.tensors.size();
  if (changed) {
    ++traffic_.exchange_rebuilds;
    s.layout_version = grid.layout_version;
    // A particle in cell layer c reaches node planes c - 1 .. c + 2, so along each axis
    // the particles of box [lo, hi) reach planes lo - 1 .. hi + 1, and those of the
    // boxes beyond its faces reach planes up to lo + 1 and from hi - 1: only nodes on
    // planes <= lo + 1 or >= hi - 1 of an inner face can be shared.
    const CellBox& box = boxes_[rank_];
    const auto coords = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid.node_coords);
    std::vector<int> nodes;
    std::vector<GlobalNode> global;
    const GlobalNode side = grid.n + 1;
    for (int node = 0; node < grid.node_count(); ++node) {
      bool shared = false;
      for (int a = 0; a < 3; ++a) {
        const int plane = coords(node, a);
        shared =
            shared || (box.lo[a] > 0 && plane <= box.lo[a] + 1) || (box.hi[a] < grid.n && plane >= box.hi[a] - 1);
      }
      if (!shared) continue;
      nodes.push_back(node);
      global.push_back((coords(node, 0) * side + coords(node, 1)) * side + coords(node, 2));
    }
    s.nodes = DeviceView<int*>("domain.shared_nodes", nodes.size());
    auto host = Kokkos::create_mirror_view(s.nodes);
    std::copy(nodes.begin(), nodes.end(), host.data());
    Kokkos::deep_copy(s.nodes, host);
    const auto comm = Teuchos::rcp(new Teuchos::MpiComm<int>(comm_));
    s.overlap = Teuchos::rcp(new NodeMap(Teuchos::OrdinalTraits<Tpetra::global_size_t>::invalid(),
                                         Teuchos::ArrayView<const GlobalNode>(global), 0, comm));
    s.owned = Tpetra::createOneToOne(s.overlap);
    s.exporter = Teuchos::rcp(new NodeExport(s.overlap, s.owned));
    s.overlap_values = s.owned_values = Teuchos::null;
  }
  if (s.overlap_values.is_null() || s.overlap_values->getNumVectors() != columns) {
    s.overlap_values = Teuchos::rcp(new NodeValues(s.overlap, columns));
    s.owned_values = Teuchos::rcp(new NodeValues(s.owned, columns));
  }
  const int count = static_cast<int>(s.nodes.extent(0));
  copy_shared_nodes(s.overlap_values->getLocalViewDevice(Tpetra::Access::OverwriteAll), s.nodes, fields, true);
  s.owned_values->putScalar(0.0);
  s.owned_values->doExport(*s.overlap_values, *s.exporter, Tpetra::ADD);
  s.overlap_values->doImport(*s.owned_values, *s.exporter, Tpetra::REPLACE);
  copy_shared_nodes(s.overlap_values->getLocalViewDevice(Tpetra::Access::ReadWrite), s.nodes, fields, false);
  Kokkos::fence();
  // Sent: the rows this rank does not own go to their owner, and come back.
  const long long remote = count - static_cast<long long>(s.owned->getNodeNumElements());
  traffic_.shared_node_sums += count;
  traffic_.shared_node_bytes += 2 * std::max(0LL, remote) * static_cast<long long>(columns * sizeof(double));
}

double DomainDecomposition::max(double value) const {
  if (size_ > 1) MPI_Allreduce(MPI_IN_PLACE, &value, 1, MPI_DOUBLE, MPI_MAX, comm_);
  return value;
}
double DomainDecomposition::min(double value) const {
  if (size_ > 1) MPI_Allreduce(MPI_IN_PLACE, &value, 1, MPI_DOUBLE, MPI_MIN, comm_);
  return value;
}
double DomainDecomposition::sum(double value) const {
  if (size_ > 1) MPI_Allreduce(MPI_IN_PLACE, &value, 1, MPI_DOUBLE, MPI_SUM, comm_);
  return value;
}
long long DomainDecomposition::sum(long long value) const {
  if (size_ > 1) MPI_Allreduce(MPI_IN_PLACE, &value, 1, MPI_LONG_LONG, MPI_SUM, comm_);
  return value;
}
bool DomainDecomposition::all(bool value) const {
  int v = value ? 1 : 0;
  if (size_ > 1) MPI_Allreduce(MPI_IN_PLACE, &v, 1, MPI_INT, MPI_MIN, comm_);
  return v != 0;
}
std::uint64_t DomainDecomposition::wrapping_sum(std::uint64_t value) const {
  if (size_ > 1) MPI_Allreduce(MPI_IN_PLACE, &value, 1, MPI_UINT64_T, MPI_SUM, comm_);
  return value;
}
std::string DomainDecomposition::broadcast(const std::string& value) const {
  if (size_ == 1) return value;
  int length = static_cast<int>(value.size());
  MPI_Bcast(&length, 1, MPI_INT, 0, comm_);
  std::string out = rank_ == 0 ? value : std::string(length, '\0');
  MPI_Bcast(out.data(), length, MPI_CHAR, 0, comm_);
  return out;
}

DomainDecomposition::Traffic DomainDecomposition::traffic() const {
  return traffic_;
}

Particles DomainDecomposition::gather(const Particles& local) const {
  const int width = particle_row_width(local);
  DeviceView<int*> rows(Kokkos::view_alloc(Kokkos::WithoutInitializing, "domain.gather_rows"), local.count);
  Kokkos::parallel_for(
      "ipg::all_rows", Kokkos::RangePolicy<ExecSpace>(0, local.count),
      KOKKOS_LAMBDA(const int p) { rows(p) = p; });
  DeviceView<double*> send(Kokkos::view_alloc(Kokkos::WithoutInitializing, "domain.gather_send"),
                           static_cast<std::size_t>(local.count) * width);
  pack_particle_rows(local, rows, send);
  Kokkos::fence();
  int mine = mpi_count(static_cast<long long>(local.count) * width, "a gathered rank's particles");
  std::vector<int> values(size_, 0);
  MPI_Gather(&mine, 1, MPI_INT, values.data(), 1, MPI_INT, 0, comm_);
  const std::vector<int> at = displacements(rank_ == 0 ? values : std::vector<int>(size_, 0));
  DeviceView<double*> received(Kokkos::view_alloc(Kokkos::WithoutInitializing, "domain.gather_receive"),
                               rank_ == 0 ? static_cast<std::size_t>(at[size_]) : 0);
  MPI_Gatherv(send.data(), mine, MPI_DOUBLE, received.data(), values.data(), at.data(), MPI_DOUBLE, 0, comm_);
  const int total = rank_ == 0 ? at[size_] / std::max(width, 1) : 0;
  Particles all = unpack_particle_rows(received, total, local);
  // Input order: row q of the result is the particle with id q.
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), all.id);
  DeviceView<int*> order(Kokkos::view_alloc(Kokkos::WithoutInitializing, "domain.input_order"), total);
  auto host_order = Kokkos::create_mirror_view(order);
  std::vector<char> seen(total, 0);
  for (int q = 0; q < total; ++q) {
    if (id(q) < 0 || id(q) >= total || seen[id(q)])
      throw std::logic_error("DomainDecomposition::gather: particle ids are not a permutation");
    seen[id(q)] = 1;
    host_order(id(q)) = q;
  }
  Kokkos::deep_copy(order, host_order);
  all.permute(order);
  return all;
}

} // namespace ipg
