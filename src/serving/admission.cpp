#include "serving/admission.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.hpp"

namespace e3d {

AdmissionGate::AdmissionGate(int slots, int queue) : slots_(slots), queue_(queue) {
  if (slots < 1) {
    throw InputError("serve: requests run at once must be at least 1 (got " +
                     std::to_string(slots) + ")");
  }
  if (queue < 0) {
    throw InputError("serve: the request queue must hold 0 or more requests (got " +
                     std::to_string(queue) + ")");
  }
}

AdmissionGate::Ticket::~Ticket() { gate_.release(*this); }

std::unique_ptr<AdmissionGate::Ticket> AdmissionGate::try_enter() {
  std::lock_guard lock(mutex_);
  if (running_ + waiting_ >= slots_ + queue_) {
    ++refused_;
    return nullptr;
  }
  ++waiting_;
  ++admitted_;
  return std::unique_ptr<Ticket>(new Ticket(*this));
}

bool AdmissionGate::wait_for_slot(Ticket& ticket, Clock::time_point deadline) {
  std::unique_lock lock(mutex_);
  if (ticket.running_) return true;
  if (!slot_freed_.wait_until(lock, deadline, [&] { return running_ < slots_; })) {
    ++timed_out_;
    return false;
  }
  --waiting_;
  ++running_;
  ticket.running_ = true;
  ticket.started_ = Clock::now();
  return true;
}

void AdmissionGate::release(Ticket& ticket) {
  {
    std::lock_guard lock(mutex_);
    if (ticket.running_) {
      --running_;
      ++completed_;
      const double s = std::chrono::duration<double>(Clock::now() - ticket.started_).count();
      mean_seconds_ = completed_ == 1 ? s : 0.8 * mean_seconds_ + 0.2 * s;
    } else {
      --waiting_;
    }
  }
  slot_freed_.notify_one();
}

int AdmissionGate::retry_after_seconds() const {
  std::lock_guard lock(mutex_);
  const double wait = mean_seconds_ * (waiting_ + 1) / slots_;
  return static_cast<int>(std::clamp(std::ceil(wait), 1.0, 60.0));
}

AdmissionGate::Stats AdmissionGate::stats() const {
  std::lock_guard lock(mutex_);
  Stats s;
  s.slots = slots_;
  s.queue = queue_;
  s.running = running_;
  s.waiting = waiting_;
  s.admitted = admitted_;
  s.refused = refused_;
  s.timed_out = timed_out_;
  s.completed = completed_;
  s.mean_call_seconds = mean_seconds_;
  return s;
}

}  // namespace e3d
