#include "mpi.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "workers.hpp"

#if DTOFSIM_MPI
#define OMPI_SKIP_MPICXX 1  // the C API only: the C++ bindings need libmpi_cxx
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>

#include <climits>
#include <optional>
#endif

namespace dtof::tb::mpi {

int world_size() {
  const char* n = std::getenv("OMPI_COMM_WORLD_SIZE");
  return n ? std::atoi(n) : 0;
}

#if !DTOFSIM_MPI

int sweep(SweepOptions options) {
  if (world_size() > 1)
    throw SweepError(
        fmt::format("mpirun started {} ranks, but this dtofsim was built without MPI "
                    "(DTOFSIM_MPI=OFF, or no OpenMPI when it was configured): each rank would "
                    "run the whole sweep; run it without mpirun, or rebuild with libopenmpi-dev",
                    world_size()));
  return tb::sweep(options);
}

#else

namespace {

namespace fs = std::filesystem;

// What a message is: a rank asks, rank 0 answers.
enum Kind : int { ready = 1, result, failed, bad_input, gone, task, none };

struct Message {
  int source = 0, kind = 0;
  std::string bytes;
};

void send(int to, Kind kind, const std::string& bytes) {
  if (bytes.size() > static_cast<std::size_t>(INT_MAX))
    throw std::runtime_error(
        fmt::format("a message of {} bytes is too long for MPI", bytes.size()));
  MPI_Send(bytes.data(), static_cast<int>(bytes.size()), MPI_CHAR, to, kind, MPI_COMM_WORLD);
}

// The next message from `from` (any rank by default); none when `wait` is false and none came.
std::optional<Message> receive(bool wait, int from = MPI_ANY_SOURCE) {
  MPI_Status st;
  int flag = 1;
  if (wait) MPI_Probe(from, MPI_ANY_TAG, MPI_COMM_WORLD, &st);
  else MPI_Iprobe(from, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &st);
  if (!flag) return std::nullopt;
  int n = 0;
  MPI_Get_count(&st, MPI_CHAR, &n);
  Message m{st.MPI_SOURCE, st.MPI_TAG, std::string(static_cast<std::size_t>(n), '\0')};
  MPI_Recv(m.bytes.data(), n, MPI_CHAR, st.MPI_SOURCE, st.MPI_TAG, MPI_COMM_WORLD,
           MPI_STATUS_IGNORE);
  return m;
}

void put_texts(Writer& w, const std::vector<std::string>& texts) {
  w.put<std::uint64_t>(texts.size());
  for (const std::string& t : texts) w.put_text(t);
}

std::vector<std::string> texts(Reader& r) {
  std::vector<std::string> out(r.get<std::uint64_t>());
  for (std::string& t : out) t = r.text();
  return out;
}

// Rank 0's side: the other ranks, as the sweep sees them.
class Ranks : public RemotePoints {
 public:
  explicit Ranks(int size) : size_(size) {}
  int ranks() const override { return size_ - 1; }
  std::vector<Event> poll() override {
    std::vector<Event> events;
    while (std::optional<Message> m = receive(false)) {
      Event e{static_cast<Event::Kind>(0), m->source, 0, {}, {}};
      Reader r(m->bytes);
      switch (m->kind) {
        case ready: e.kind = Event::ready; break;
        case result:
          e.kind = Event::result;
          e.point = r.get<std::uint64_t>();
          for (auto n = r.get<std::uint64_t>(); n-- > 0;) {
            RemotePoints::File f;
            f.name = r.text();
            f.bytes = r.text();
            e.files.push_back(std::move(f));
          }
          break;
        case failed:
        case bad_input:
          e.kind = m->kind == failed ? Event::failed : Event::bad_input;
          e.why = r.text();
          break;
        default: e.kind = Event::gone;
      }
      events.push_back(std::move(e));
    }
    return events;
  }
  void give(int rank, std::size_t point, const std::string& label, const PointRun& run) override {
    Writer w;
    w.put<std::uint64_t>(point);
    w.put_text(label);
    w.put_text(run.out_dir);
    put_texts(w, run.sets);
    put_texts(w, run.argv);
    send(rank, task, w.bytes);
  }
  void refuse(int rank) override { send(rank, none, ""); }

 private:
  int size_;
};

// The files of a point's run (its directory holds files only).
std::vector<RemotePoints::File> files_of(const std::string& dir) {
  std::vector<RemotePoints::File> files;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    if (!e.is_regular_file())
      throw std::runtime_error(fmt::format("{} is not a regular file", e.path().string()));
    std::ifstream in(e.path(), std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    files.push_back({e.path().filename().string(), bytes.str()});
  }
  return files;
}

// Tells rank 0, which prints it and ends every rank (MPI_Abort): this rank
// waits for that, or a signal; returns the exit code.
int fail(const SweepOptions& o, Kind kind, const std::string& why) {
  Writer w;
  w.put_text(why);
  send(0, kind, w.bytes);
  while (!(o.stop_flag && *o.stop_flag)) {
    receive(false, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return 128 + static_cast<int>(*o.stop_flag);
}

// A rank >= 1: asks for a point per free local worker, runs it into a
// temporary directory of this node, and sends its files to rank 0.
int serve(const SweepOptions& o, int rank) {
  std::string tmp =
      (fs::temp_directory_path() / fmt::format("dtofsim-rank{}-XXXXXX", rank)).string();
  if (!::mkdtemp(tmp.data()))
    throw std::runtime_error(fmt::format("rank {}: cannot create a directory in {}", rank,
                                         fs::temp_directory_path().string()));
  struct Removed {
    std::string dir;
    ~Removed() {
      std::error_code ignored;
      fs::remove_all(dir, ignored);
    }
  } removed{tmp};
  struct Running {
    std::size_t point;
    std::string label, dir;
  };
  std::map<std::size_t, Running> running;  // worker -> its point
  Pool pool([&](std::size_t w, const std::string& why) {
    return fmt::format("the worker of point {} ({}) {}", running[w].point, running[w].label, why);
  });
  std::size_t asked = 0;
  bool more = true;
  const auto jobs = static_cast<std::size_t>(o.jobs);
  if (o.started) o.started();  // a signal stops the loop below
  try {
    while (more || asked > 0 || !running.empty()) {
      if (o.stop_flag && *o.stop_flag) return 128 + static_cast<int>(*o.stop_flag);
      for (; more && asked + running.size() < jobs; ++asked) send(0, ready, "");
      while (std::optional<Message> m = receive(false, 0)) {
        --asked;
        if (m->kind == none) {
          more = false;
          continue;
        }
        Reader r(m->bytes);
        const auto point = r.get<std::uint64_t>();
        std::string label = r.text(), out = r.text();
        PointRun run{texts(r), tmp + "/" + fs::path(out).filename().string(), texts(r)};
        const std::size_t w = pool.spawn([&](const Channel& c) { point_worker(o, run, c); });
        running[w] = {point, std::move(label), run.out_dir};
        pool.give(w, "");
      }
      for (const Pool::Message& m : pool.wait(10)) {
        const Running p = running[m.worker];
        if (m.tag == Tag::bad_input)
          return fail(o, bad_input,
                      fmt::format("sweep point {} ({}): {}", p.point, p.label, m.payload));
        pool.join(m.worker);
        running.erase(m.worker);
        Writer w;
        w.put<std::uint64_t>(p.point);
        const std::vector<RemotePoints::File> files = files_of(p.dir);
        w.put<std::uint64_t>(files.size());
        for (const RemotePoints::File& f : files) {
          w.put_text(f.name);
          w.put_text(f.bytes);
        }
        send(0, result, w.bytes);
        fs::remove_all(p.dir);
      }
    }
  } catch (const std::exception& e) {
    return fail(o, failed, e.what());
  }
  send(0, gone, "");
  return 0;
}

}  // namespace

int sweep(SweepOptions o) {
  MPI_Init(nullptr, nullptr);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  int rc = 0;
  try {
    if (rank == 0) {
      Ranks ranks(size);
      o.remote = &ranks;
      rc = tb::sweep(o);
    } else {
      rc = serve(o, rank);
    }
  } catch (const BadInput& e) {
    std::fprintf(stderr, "dtofsim: error: %s\n", e.what());
    rc = 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dtofsim: error: %s\n", e.what());
    rc = 1;
  }
  std::fflush(stdout);
  std::fflush(stderr);
  if (rc != 0) MPI_Abort(MPI_COMM_WORLD, rc);  // mpirun must not wait for the other ranks
  MPI_Finalize();
  return rc;
}

#endif

}  // namespace dtof::tb::mpi
