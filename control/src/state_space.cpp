// StateSpace::validate — plain size and finiteness checks.
// Method: compare every matrix's dimensions with n = rows(A), m = cols(B), p = rows(C) and scan
// for NaN/Inf; the first offending matrix is named in the DesignError so callers can fix it.
#include "maglev/control/state_space.h"

#include <cmath>
#include <string>

namespace maglev::control {

namespace {

std::string dims(const Matrix& M) {
  return std::to_string(M.rows()) + "x" + std::to_string(M.cols());
}

}  // namespace

void StateSpace::validate() const {
  const Eigen::Index n = A.rows();
  if (A.cols() != n) {
    throw DesignError("StateSpace: A must be square, got " + dims(A));
  }
  if (B.rows() != n) {
    throw DesignError("StateSpace: B must have " + std::to_string(n) + " rows (rows of A), got " +
                      dims(B));
  }
  if (C.cols() != n) {
    throw DesignError("StateSpace: C must have " + std::to_string(n) +
                      " columns (rows of A), got " + dims(C));
  }
  if (D.rows() != C.rows() || D.cols() != B.cols()) {
    throw DesignError("StateSpace: D must be " + std::to_string(C.rows()) + "x" +
                      std::to_string(B.cols()) + " (outputs x inputs), got " + dims(D));
  }
  const struct {
    const char* name;
    const Matrix* m;
  } all[] = {{"A", &A}, {"B", &B}, {"C", &C}, {"D", &D}};
  for (const auto& e : all) {
    if (!e.m->allFinite()) {
      throw DesignError(std::string("StateSpace: ") + e.name + " has a non-finite entry");
    }
  }
  if (!std::isfinite(dt) || dt < 0.0) {
    throw DesignError("StateSpace: dt must be finite and >= 0 (0 = continuous), got " +
                      std::to_string(dt));
  }
}

IntegralAugmented with_integral(const StateSpace& s) {
  const auto n = s.A.rows();
  IntegralAugmented a{Matrix::Zero(n + 1, n + 1), Matrix::Zero(n + 1, s.B.cols())};
  a.A.topLeftCorner(n, n) = s.A;
  a.A.block(n, 0, 1, n) = -s.C.row(0);
  a.B.topRows(n) = s.B;
  return a;
}

}  // namespace maglev::control
