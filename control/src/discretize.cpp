// Discretization (c2d) by zero-order hold and Tustin.
// Methods:
//  - zoh: one matrix exponential of the block matrix [A B; 0 0]·Ts (Eigen's MatrixFunctions:
//    Padé approximant with scaling and squaring), whose top blocks are e^(A Ts) and
//    ∫₀^Ts e^(Aτ)dτ B. This is exact for singular A (integrators) where A⁻¹(e^(ATs) − I)B fails.
//  - tustin: the balanced bilinear formulas of the header with F = (I − A Ts/2)⁻¹ from an LU
//    factorization; a pole at s = 2/Ts makes I − A Ts/2 singular and is reported.
//  - transfer functions go through tf2ss → c2d → ss2tf so both paths share one implementation.
#include "maglev/control/discretize.h"

#include <unsupported/Eigen/MatrixFunctions>

#include <cmath>
#include <complex>
#include <string>

namespace maglev::control {

namespace {

void check_ts(double Ts) {
  if (!std::isfinite(Ts) || !(Ts > 0.0)) {
    throw DesignError("c2d: Ts must be finite and > 0, got " + std::to_string(Ts));
  }
}

}  // namespace

StateSpace c2d(const StateSpace& sys, double Ts, Discretization method) {
  sys.validate();
  check_ts(Ts);
  if (sys.is_discrete()) {
    throw DesignError("c2d: sys is already discrete (dt = " + std::to_string(sys.dt) + ")");
  }
  const Eigen::Index n = sys.A.rows();
  const Eigen::Index m = sys.B.cols();
  StateSpace d;
  d.dt = Ts;
  if (n == 0) {
    d = sys;
    d.dt = Ts;
    return d;
  }
  if (method == Discretization::zoh) {
    Matrix M = Matrix::Zero(n + m, n + m);
    M.topLeftCorner(n, n) = sys.A * Ts;
    M.topRightCorner(n, m) = sys.B * Ts;
    const Matrix E = M.exp();
    if (!E.allFinite()) throw DesignError("c2d: the matrix exponential of A Ts overflowed");
    d.A = E.topLeftCorner(n, n);
    d.B = E.topRightCorner(n, m);
    d.C = sys.C;
    d.D = sys.D;
    return d;
  }
  // Tustin.
  const Matrix I = Matrix::Identity(n, n);
  Eigen::EigenSolver<Matrix> es(sys.A, false);
  if (es.info() == Eigen::Success) {
    for (Eigen::Index i = 0; i < n; ++i) {
      const std::complex<double> h = es.eigenvalues()(i) * (Ts / 2.0);
      if (std::abs(1.0 - h) <= 1e-10 * std::max(1.0, std::abs(h))) {
        throw DesignError("c2d: tustin is undefined: sys has a pole at s = 2/Ts = " +
                          std::to_string(2.0 / Ts) + " rad/s");
      }
    }
  }
  const Eigen::PartialPivLU<Matrix> lu(I - sys.A * (Ts / 2.0));
  const Matrix F = lu.inverse();
  if (!F.allFinite()) {
    throw DesignError("c2d: tustin is undefined: I - A Ts/2 is singular (pole at s = 2/Ts)");
  }
  const double r = std::sqrt(Ts);
  d.A = F * (I + sys.A * (Ts / 2.0));
  d.B = F * sys.B * r;
  d.C = r * sys.C * F;
  d.D = sys.D + sys.C * F * sys.B * (Ts / 2.0);
  return d;
}

TransferFunction c2d(const TransferFunction& tf, double Ts, Discretization method) {
  tf.validate();
  check_ts(Ts);
  if (tf.dt > 0.0) {
    throw DesignError("c2d: tf is already discrete (dt = " + std::to_string(tf.dt) + ")");
  }
  return ss2tf(c2d(tf2ss(tf), Ts, method));
}

}  // namespace maglev::control
