#pragma once
// The project's exception hierarchy (STYLE.md rule 4). Every error a user can meet carries a
// message that names the file or value at fault, what was wrong and, where possible, what to do.
//
//   Error            base of everything elevate3d throws on purpose
//   ├─ InputError    bad user data: malformed, hostile or unsupported files, NaN, wrong shapes
//   ├─ IoError       the file system refused: cannot open, cannot write, cannot rename
//   ├─ BackendError  a model backend failed (later issues)
//   └─ SolverError   a numerical solver did not converge or met a singular system (later issues)
//
// The command-line tool maps InputError, IoError and SolverError (non-convergence on the user's
// data, which the user's options can change) to exit code 1 and anything else to 2.

#include <stdexcept>
#include <string>

namespace e3d {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class InputError : public Error {
 public:
  using Error::Error;
};

class IoError : public Error {
 public:
  using Error::Error;
};

class BackendError : public Error {
 public:
  using Error::Error;
};

class SolverError : public Error {
 public:
  using Error::Error;
};

}  // namespace e3d
