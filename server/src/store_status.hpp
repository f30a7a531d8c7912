// How a storage outcome becomes an answer: one mapping for every route and
// session, so a full disk is a 503 with Retry-After everywhere and never a 500.
#pragma once

#include <string>

#include "d4gr/api/problem.hpp"
#include "d4gr/storage/error.hpp"

namespace d4gr::server {

// `what` says what was being written ("the event log", "the token").
inline api::Problem problem_of(const storage::Status& st, const std::string& what) {
  using storage::errc;
  api::Problem p;
  switch (st.code()) {
    case errc::busy:
      p = {api::errc::storage_busy, what + " is busy: " + st.to_string()};
      p.retry_after = 1;
      break;
    case errc::unavailable:
      p = {api::errc::storage_unavailable, what + " cannot be written now: " + st.message()};
      p.retry_after = 5;
      break;
    case errc::stopped:
      p = {api::errc::shutting_down, "the server is shutting down"};
      p.retry_after = 1;
      break;
    default:
      p = {api::errc::internal, what + " failed: " + st.to_string()};
  }
  return p;
}

// This replica's ownership lease is not fresh (replica.hpp): it must not write now.
inline api::Problem lease_problem() {
  api::Problem p{api::errc::storage_unavailable, "this replica cannot renew its ownership lease now; retry"};
  p.retry_after = 1;
  return p;
}

// Another replica took session `id` over while the request was here: retry (it is redirected).
inline api::Problem moved_problem(const std::string& id) {
  api::Problem p{api::errc::session_moved, "session " + id + " moved to another replica; retry"};
  p.retry_after = 1;
  return p;
}

}  // namespace d4gr::server
