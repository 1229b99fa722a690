#pragma once
// The bounded request queue of `elevate3d serve` (issue 19): at most `slots` model calls run at
// once and at most `queue` more wait for a slot. A request that finds slots + queue places taken
// is refused at once (the server answers 503 with Retry-After, before reading its body); one that
// waits longer than its deadline gives its place up (503 too). Without the bound, many clients
// sharing one worker would pile up in memory and time out one after another.
//
// Retry-After: the expected wait until a slot frees for a client that comes back, from the mean
// duration of the model calls so far (an exponential moving average, weight 0.2 on the newest):
// ceil(mean × (waiting + 1) / slots) seconds, at least 1 (HTTP's unit) and at most 60; 1 before
// any call has finished.
//
// Thread-safe: every member may be called from any thread.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>

namespace e3d {

class AdmissionGate {
 public:
  using Clock = std::chrono::steady_clock;

  // Throws InputError for slots < 1 or queue < 0.
  AdmissionGate(int slots, int queue);
  AdmissionGate(const AdmissionGate&) = delete;
  AdmissionGate& operator=(const AdmissionGate&) = delete;

  // A request's place: waiting from try_enter(), running after wait_for_slot() returned true.
  // Released (and the next waiting request woken) when destroyed; must not outlive its gate.
  class Ticket {
   public:
    Ticket(const Ticket&) = delete;
    Ticket& operator=(const Ticket&) = delete;
    ~Ticket();
    [[nodiscard]] bool running() const { return running_; }

   private:
    friend class AdmissionGate;
    explicit Ticket(AdmissionGate& gate) : gate_(gate) {}
    AdmissionGate& gate_;
    bool running_ = false;
    Clock::time_point started_;
  };

  // A waiting place for a new request, or null when slots + queue requests hold one already (the
  // refusal is counted).
  [[nodiscard]] std::unique_ptr<Ticket> try_enter();

  // Waits until a slot is free or `deadline` passes; true when `ticket` now runs. A ticket that
  // timed out stays waiting until it is destroyed (the timeout is counted).
  [[nodiscard]] bool wait_for_slot(Ticket& ticket, Clock::time_point deadline);

  // Seconds a refused client should wait before it tries again (see the header comment).
  [[nodiscard]] int retry_after_seconds() const;

  struct Stats {
    int slots = 0, queue = 0;
    int running = 0, waiting = 0;  // now
    std::int64_t admitted = 0;     // tickets handed out
    std::int64_t refused = 0;      // try_enter() calls that found no place
    std::int64_t timed_out = 0;    // waits that passed their deadline
    std::int64_t completed = 0;    // running tickets released
    double mean_call_seconds = 0.0;
  };
  [[nodiscard]] Stats stats() const;

 private:
  void release(Ticket& ticket);

  const int slots_;
  const int queue_;
  mutable std::mutex mutex_;
  std::condition_variable slot_freed_;
  int running_ = 0;
  int waiting_ = 0;
  std::int64_t admitted_ = 0, refused_ = 0, timed_out_ = 0, completed_ = 0;
  double mean_seconds_ = 0.0;
};

}  // namespace e3d
