#include "pixel/shared_tdc.hpp"

#include <utility>

namespace dtof::pixel {

NeighbourShots::NeighbourShots(sc_core::sc_module_name name, const shot_if& sequencer, int address)
    : sc_module(name), sequencer_(&sequencer), address_(static_cast<std::uint64_t>(address)) {}

void NeighbourShots::put(const ShotInfo& shot) {
  shot_ = shot;
  shot_.key.pixel += address_;
  put_all(out, shot_);
}

const ShotInfo& NeighbourShots::current() const {
  shot_ = sequencer_->current();
  shot_.key.pixel += address_;
  return shot_;
}

void SharedTdcInput::put(const OrOutput& in) {
  for (const Edge& e : *in.edges)
    if (e.rising) tdc_->arbiter_.offer(address_, e.t, e.t);
  if (in.shot->last_slice) tdc_->shot_done(address_, *in.shot, true);
}

void SharedTdcInput::put(const CoincidenceOutput& in) {
  for (const Trigger& t : *in.triggers) tdc_->arbiter_.offer(address_, t.at, t.stamp);
  if (in.shot->last_slice) tdc_->shot_done(address_, *in.shot, false);
}

SharedTdcModule::SharedTdcModule(sc_core::sc_module_name name, TdcConfig config, int pixels)
    : sc_module(name), in("in", static_cast<std::size_t>(pixels),
                          [this](const char* n, std::size_t i) {
                            return new SharedTdcInput(n, *this, static_cast<int>(i));
                          }),
      out("out", static_cast<std::size_t>(pixels)),
      counted("counted", static_cast<std::size_t>(pixels)), kernel_(std::move(config)),
      arbiter_(pixels) {}

// The pixels run a shot one after the other (each slice by slice); the TDC
// converts once all of them are through it, on the group's (pixel 0's) streams.
void SharedTdcModule::shot_done(int pixel, const ShotInfo& shot, bool counts_triggers) {
  if (pixel == 0) shot_ = shot;  // a slice of it: gone once pixel 0 is through
  if (counts_triggers) put_all(counted[pixel], TriggerCount{arbiter_.offered(pixel)});
  if (++finished_ < arbiter_.pixels()) return;
  if (arbiter_.winner() >= 0)
    put_all(out[arbiter_.winner()],
            TdcOutput{&shot_, kernel_.convert(arbiter_.stop_s(), shot_.key)});
  finished_ = 0;
  arbiter_.start();
}

PinSharedTdc::PinSharedTdc(sc_core::sc_module_name name, TdcConfig config, int pixels)
    : sc_module(name), stop("stop", static_cast<std::size_t>(pixels)),
      stamp("stamp", static_cast<std::size_t>(pixels)),
      out("out", static_cast<std::size_t>(pixels)),
      counted("counted", static_cast<std::size_t>(pixels)), kernel_(std::move(config)),
      arbiter_(pixels) {
  SC_HAS_PROCESS(PinSharedTdc);
  SC_METHOD(on_laser);
  sensitive << laser.pos();
  dont_initialize();
  SC_METHOD(on_stop);
  for (auto& s : stop) sensitive << s.pos();
  dont_initialize();
  SC_METHOD(on_decide);
  sensitive << decide_;
  dont_initialize();
}

void PinSharedTdc::on_laser() {
  t0_ = sc_core::sc_time_stamp();
  arbiter_.start();
}

void PinSharedTdc::on_stop() {
  const double now = (sc_core::sc_time_stamp() - t0_).to_seconds();
  const bool first = arbiter_.winner() < 0;
  for (int i = 0; i < arbiter_.pixels(); ++i) {
    if (!stop[i].posedge()) continue;
    arbiter_.offer(i, now, stamp[i].size() ? stamp[i]->read() : now);
    if (stamp[i].size() == 0) put_all(counted[i], TriggerCount{arbiter_.offered(i)});
  }
  if (first) decide_.notify(sc_core::sc_time(1, sc_core::SC_FS));
}

void PinSharedTdc::on_decide() {
  const ShotInfo& s = shot->current();
  const TdcSample sample = kernel_.convert(arbiter_.stop_s(), s.key);
  put_all(out[arbiter_.winner()], TdcOutput{&s, sample});
  if (sample.kind == TdcSample::Kind::code) code.write(static_cast<int>(sample.code));
  address.write(arbiter_.winner());
}

}  // namespace dtof::pixel
