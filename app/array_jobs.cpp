#include "array_jobs.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <stdexcept>
#include <type_traits>

#include "physics/bad_input.hpp"
#include "workers.hpp"

namespace dtof::tb {

namespace {

using Clock = std::chrono::steady_clock;

// ---------------------------------------------------------------- the bytes of a pixel

// Each composite's fields, listed once for both directions (F: Put or Get).
template <class F>
void members(F& f, readout::Undefined& u) {
  f(u.value), f(u.reason);
}
template <class F>
void members(F& f, readout::Figure& x) {
  f(x.value), f(x.stderr), f(x.undefined);
}
template <class F>
void members(F& f, readout::Fraction& x) {
  members(f, static_cast<readout::Figure&>(x));
  f(x.count), f(x.total), f(x.low), f(x.high);
}
template <class F>
void members(F& f, readout::BlindWindow& x) {
  f(x.centroid_m), f(x.half_width_m), f(x.bin_width_m);
}
template <class F>
void members(F& f, readout::Assessment& x) {
  f(x.measurements), f(x.detected_fraction), f(x.mean_m), f(x.precision_m), f(x.accuracy_m);
  f(x.correct_fraction_truth), f(x.correct_fraction_blind), f(x.blind_window);
}
template <class F>
void members(F& f, readout::PrecisionBound& x) {
  f(x.precision_m), f(x.signal_counts), f(x.background_per_bin);
}
template <class F>
void members(F& f, EstimatorResult& x) {
  f(x.name), f(x.assessment);
}
template <class F>
void members(F& f, ConvergenceTarget& x) {
  f(x.rel_error), f(x.figure);
}
template <class F>
void members(F& f, Warning& x) {
  f(x.code), f(x.message);
}
// Every field: what the outputs use today, and whatever they use tomorrow.
template <class F>
void members(F& f, RunResult& r) {
  f(r.budget), f(r.window_s), f(r.shots), f(r.events), f(r.interrupted), f(r.shots_run);
  f(r.shots_planned), f(r.runtime_s), f(r.level), f(r.batch), f(r.warnings);
  f(r.detected_fraction), f(r.photon_rate_hz), f(r.spad_detection_rate_hz);
  f(r.or_tree_pulse_rate_hz), f(r.or_tree_lost_rate_hz), f(r.trigger_rate_hz);
  f(r.spad_events_examined), f(r.spad_detections), f(r.or_tree_pulses), f(r.or_tree_merged);
  f(r.or_tree_suppressed), f(r.triggers), f(r.tdc_codes), f(r.tdc_overflows);
  f(r.tdc_underflows), f(r.no_stop), f(r.or_tree_latency_s), f(r.histogram), f(r.tdc_lsb_s);
  f(r.tdc_edges_lsb), f(r.tdc_code_offset_lsb), f(r.measurements), f(r.readout);
  f(r.precision_bound), f(r.convergence), f(r.traced_shots), f(r.wave_stride_s);
}
template <class F>
void members(F& f, PixelResult& p) {
  f(p.pixel), f(p.run);
}

struct Put {
  Writer& w;
  template <class T>
  void operator()(const T& v) {
    if constexpr (std::is_trivially_copyable_v<T>) w.put(v);
    else members(*this, const_cast<T&>(v));  // members() only reads through Put
  }
  void operator()(const std::string& s) { w.put_text(s); }
  void operator()(const Warnings& x) { (*this)(x.list()); }
  template <class T>
  void operator()(const std::optional<T>& v) {
    w.put(v.has_value());
    if (v) (*this)(*v);
  }
  template <class T>
  void operator()(const std::vector<T>& v) {
    w.put<std::uint64_t>(v.size());
    for (const T& x : v) (*this)(x);
  }
};

struct Get {
  Reader& r;
  template <class T>
  void operator()(T& v) {
    if constexpr (std::is_trivially_copyable_v<T>) v = r.get<T>();
    else members(*this, v);
  }
  void operator()(std::string& s) { s = r.text(); }
  void operator()(Warnings& x) {
    std::vector<Warning> list;
    (*this)(list);
    x = Warnings(false);  // printed (or not) where the pixel ran
    for (const Warning& w : list) x.add(w.code, w.message);
  }
  template <class T>
  void operator()(std::optional<T>& v) {
    v.reset();
    if (r.get<bool>()) (*this)(v.emplace());
  }
  template <class T>
  void operator()(std::vector<T>& v) {
    v.resize(r.get<std::uint64_t>());
    for (T& x : v) (*this)(x);
  }
};

// ---------------------------------------------------------------- blocks

// Parent -> worker: the pixels [first, end).
struct Block {
  std::uint64_t first = 0, end = 0;
};

// A few pixels: at 1000 shots a pixel of the Fig. 15 scene takes about 1.5 ms,
// so a block of 4 is ~100 pipe round trips long and the last one runs alone
// for ~6 ms. Heavier pixels (more shots) go one by one, so that the progress
// line moves and the tail stays short; a small frame gets single pixels, so
// that every worker has at least 8 blocks to balance.
std::uint64_t block_pixels(std::uint64_t pixels, std::uint64_t shots_per_pixel, int jobs) {
  constexpr std::uint64_t kMaxBlockPixels = 4, kMaxBlockShots = 4096;
  return std::clamp<std::uint64_t>(
      std::min(pixels / (8 * static_cast<std::uint64_t>(jobs)), kMaxBlockShots / shots_per_pixel),
      1, kMaxBlockPixels);
}

std::string block_bytes(ArrayTestbench& bench, const Block& b) {
  return pixels_to_bytes(run_pixels(bench, b.first, b.end));
}

std::string block_task(const Block& b) {
  Writer w;
  w.put(b);
  return w.bytes;
}

// A worker: one elaboration, then the blocks it is handed. Bad input (a
// pixel's scene refused) goes back as such: the parent reports it as -j 1 would.
void array_worker(const scene::Scene& s, const RunOptions& o, const Channel& c) {
  try {
    ArrayTestbench bench(s, o);
    for (std::string task; c.next(task);)
      c.send(Tag::result, block_bytes(bench, Reader(task).get<Block>()));
  } catch (const BadInput& e) {
    c.send(Tag::bad_input, e.what());
  }
}

// The frame being assembled: each pixel in its slot, whoever ran it.
struct Frame {
  std::vector<PixelResult> pixels;
  std::vector<bool> have;
  std::uint64_t done = 0;
  bool interrupted = false;
  explicit Frame(std::uint64_t n) : pixels(n), have(n, false) {}
  void take(const std::string& bytes) {
    for (PixelResult& p : pixels_from_bytes(bytes)) {
      if (p.run.interrupted) {  // stopped in the middle: not a pixel of the frame
        interrupted = true;
        continue;
      }
      const std::uint64_t i = p.pixel.index;
      if (i >= pixels.size() || have[i])
        throw std::runtime_error("run -j: a pixel sent twice or outside the frame");
      pixels[i] = std::move(p);
      have[i] = true;
      ++done;
    }
  }
  // The completed pixels, in index order.
  std::vector<PixelResult> completed() {
    std::vector<PixelResult> out;
    for (std::size_t i = 0; i < pixels.size(); ++i)
      if (have[i]) out.push_back(std::move(pixels[i]));
    return out;
  }
};

}  // namespace

std::string pixels_to_bytes(const std::vector<PixelResult>& pixels) {
  Writer w;
  Put put{w};
  for (const PixelResult& p : pixels) put(p);
  return w.bytes;
}

std::vector<PixelResult> pixels_from_bytes(const std::string& bytes) {
  Reader r(bytes);
  Get get{r};
  std::vector<PixelResult> out;
  while (!r.done()) get(out.emplace_back());
  return out;
}

ArrayResult run_array(const scene::Scene& s, const RunOptions& opt, int jobs) {
  const auto start = Clock::now();
  const std::uint64_t pixels = s.array.pixels();
  const std::uint64_t per_pixel = s.acquisition.shots * s.acquisition.measurements;
  const std::uint64_t size = block_pixels(pixels, per_pixel, jobs);
  const auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  const auto stopped = [&] { return opt.stop_flag && *opt.stop_flag; };
  Frame frame(pixels);
  double reported = -1e9;
  const auto progress = [&] {
    if (!opt.progress || elapsed() - reported < opt.progress_interval_s) return;
    reported = elapsed();
    opt.progress(frame.done * per_pixel, pixels * per_pixel, reported);
  };
  const auto next_block = [&](std::uint64_t& next) {
    const Block b{next, std::min(pixels, next + size)};
    next = b.end;
    return b;
  };

  std::uint64_t next = 0;  // the first pixel not handed out
  if (jobs == 1) {
    ArrayTestbench bench(s, opt);
    while (next < pixels && !frame.interrupted) {
      frame.take(block_bytes(bench, next_block(next)));
      progress();
    }
  } else {
    // The workers print nothing and stop when killed: the parent watches the flag.
    RunOptions w = opt;
    w.stop_flag = nullptr;
    w.progress = nullptr;
    w.print_warnings = false;
    std::vector<Block> given;  // each worker's block
    Pool pool([&](std::size_t i, const std::string& why) {
      const std::string block =
          pool.busy(i) ? fmt::format(" (pixels {} to {})", given[i].first, given[i].end - 1) : "";
      return fmt::format("run -j: worker {} of {}{} {}; no outputs written", i + 1, pool.size(),
                         block, why);
    });
    const std::uint64_t blocks = (pixels + size - 1) / size;
    for (std::uint64_t i = 0; i < std::min<std::uint64_t>(jobs, blocks); ++i)
      pool.spawn([&](const Channel& c) { array_worker(s, w, c); });
    given.resize(pool.size());
    while (frame.done < pixels && !stopped()) {
      for (std::size_t i = 0; i < pool.size(); ++i)
        if (!pool.busy(i) && next < pixels) {
          given[i] = next_block(next);
          pool.give(i, block_task(given[i]));
        }
      for (const Pool::Message& m : pool.wait(100)) {
        if (m.tag == Tag::bad_input) throw BadInput(m.payload);
        if (m.tag != Tag::result)
          throw std::runtime_error(fmt::format("run -j: worker {} of {} sent an unexpected message",
                                               m.worker + 1, pool.size()));
        frame.take(m.payload);
      }
      progress();
    }
    frame.interrupted = frame.done < pixels;
    for (std::size_t i = 0; i < pool.size(); ++i) {
      if (frame.interrupted) pool.stop(i);
      else pool.join(i);  // reaped: its peak memory counts in peak_rss_mb
    }
  }
  ArrayResult a;
  a.interrupted = frame.interrupted;
  a.pixels = frame.completed();
  a.runtime_s = elapsed();
  return a;
}

}  // namespace dtof::tb
