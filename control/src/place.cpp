// Pole placement and observer gains.
// Methods:
//  - Single input: Ackermann's formula K = e_nᵀ W⁻¹ φ(A), evaluated in controller-Hessenberg
//    coordinates (an orthogonal U with Uᵀb = β e₁ and H = UᵀAU upper Hessenberg). There the
//    controllability matrix W is upper triangular, so e_nᵀ W⁻¹ is e_nᵀ/(β Π h_{i+1,i}) and no
//    ill-conditioned Krylov matrix has to be inverted; φ(H) is applied to e_nᵀ from the left as
//    a product of real linear and quadratic factors (H − pI), (H² − 2aH + (a²+b²)I), so complex
//    conjugate poles give a real K without forming the characteristic polynomial.
//  - Multi input: Heymann's construction. A chain x₁ = b_j/‖b_j‖, x_{k+1} ∝ A x_k + B u_k, with
//    u_k = 0 when A x_k is about as independent of x₁..x_k as any candidate and otherwise the
//    scaled unit input that makes x_{k+1} most independent (so X = [x₁..x_n] stays well
//    conditioned), gives F with (A + BF) cyclic from the single input b_j. The SISO gain
//    k for (A + BF, b_j) then yields K = −F + e_j k. Each start column j and two fixed policies
//    are tried in order and the gain whose eig(A − BK) is closest to the request is returned, so
//    the result is deterministic; the gain is valid but not minimum-norm.
//  - Observers by duality (place on Aᵀ, Cᵀ), the reduced-order observer by placing eig(A22 − L A12)
//    on the dual pair (A22ᵀ, A12ᵀ) and the Gopinath formulas of the header.
#include "maglev/control/place.h"

#include "maglev/control/analysis.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <string>
#include <vector>

namespace maglev::control {

namespace {

using cd = std::complex<double>;

std::string dims(const Matrix& M) {
  return std::to_string(M.rows()) + "x" + std::to_string(M.cols());
}

ComplexVector eig(const Matrix& M) {
  if (M.rows() == 0) return ComplexVector(0);
  Eigen::EigenSolver<Matrix> es(M, false);
  if (es.info() != Eigen::Success) throw DesignError("eigenvalue computation did not converge");
  return es.eigenvalues();
}

struct Poles {
  std::vector<double> real;
  std::vector<std::pair<double, double>> pairs;  // (re, im > 0)
};

Poles check_poles(const ComplexVector& poles, Eigen::Index n, const std::string& fn) {
  if (poles.size() != n) {
    throw DesignError(fn + ": poles must have " + std::to_string(n) + " entries, got " +
                      std::to_string(poles.size()));
  }
  if (!poles.allFinite()) throw DesignError(fn + ": poles must be finite");
  Poles out;
  std::vector<bool> used(static_cast<std::size_t>(n), false);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (used[static_cast<std::size_t>(i)]) continue;
    const cd p = poles(i);
    const double tol = 1e-9 * std::abs(p);
    if (std::abs(p.imag()) <= tol) {
      out.real.push_back(p.real());
      used[static_cast<std::size_t>(i)] = true;
      continue;
    }
    // Find the unused conjugate partner that matches best.
    Eigen::Index best = -1;
    double best_err = std::numeric_limits<double>::infinity();
    for (Eigen::Index j = i + 1; j < n; ++j) {
      if (used[static_cast<std::size_t>(j)]) continue;
      const double err = std::abs(poles(j) - std::conj(p));
      if (err < best_err) {
        best_err = err;
        best = j;
      }
    }
    if (best < 0 || best_err > tol) {
      throw DesignError(fn + ": poles must come in complex conjugate pairs; pole " +
                        std::to_string(i) + " (" + std::to_string(p.real()) +
                        (p.imag() < 0 ? " - " : " + ") + std::to_string(std::abs(p.imag())) +
                        "j) has no conjugate partner");
    }
    used[static_cast<std::size_t>(i)] = true;
    used[static_cast<std::size_t>(best)] = true;
    const cd q = poles(best);
    out.pairs.emplace_back(0.5 * (p.real() + q.real()), 0.5 * std::abs(p.imag() - q.imag()));
  }
  return out;
}

// Householder reflector P (symmetric, orthogonal) with P v = β e₁.
Matrix householder_to_e1(const Vector& v, double& beta) {
  const Eigen::Index n = v.size();
  const double nv = v.norm();
  beta = v(0) > 0 ? -nv : nv;
  Vector w = v;
  w(0) -= beta;
  const double nw = w.squaredNorm();
  Matrix P = Matrix::Identity(n, n);
  if (nw > 0.0) P -= 2.0 * w * w.transpose() / nw;
  return P;
}

// Single-input Ackermann in controller-Hessenberg form. b is n×1, assumed controllable.
Eigen::RowVectorXd ackermann(const Matrix& A, const Vector& b, const Poles& p,
                             const std::string& fn) {
  const Eigen::Index n = A.rows();
  double beta = 0.0;
  const Matrix P = householder_to_e1(b, beta);
  const Matrix A1 = P * A * P;
  Matrix U = P;
  Matrix H = A1;
  if (n > 2) {
    Eigen::HessenbergDecomposition<Matrix> hd(A1);
    const Matrix Qh = hd.matrixQ();
    H = hd.matrixH();
    U = P * Qh;
  }
  double denom = beta;
  for (Eigen::Index i = 0; i + 1 < n; ++i) denom *= H(i + 1, i);
  if (!(std::abs(denom) > 0.0) || !std::isfinite(denom)) {
    throw DesignError(fn + ": uncontrollable (A, B)");
  }
  Eigen::RowVectorXd r = Eigen::RowVectorXd::Zero(n);
  r(n - 1) = 1.0;
  for (double s : p.real) r = r * H - s * r;
  for (const auto& [a, w] : p.pairs) {
    const Eigen::RowVectorXd rH = r * H;
    r = rH * H - 2.0 * a * rH + (a * a + w * w) * r;
  }
  const Eigen::RowVectorXd kh = r / denom;
  return kh * U.transpose();
}

// Heymann: F (m×n) with (A + B F, B e_j1) controllable, starting the chain at column j1.
// u = 0 is kept at a step when its independence is at least `keep_zero` times the best
// candidate's. Returns false when the chain breaks down (no independent candidate).
bool heymann(const Matrix& A, const Matrix& B, Eigen::Index j1, double keep_zero, Matrix& F) {
  const Eigen::Index n = A.rows();
  const Eigen::Index m = B.cols();
  if (B.col(j1).norm() == 0.0) return false;
  Matrix X = Matrix::Zero(n, n);
  Matrix Uin = Matrix::Zero(m, n);
  Matrix Qb = Matrix::Zero(n, n);  // orthonormal basis of span{x_1..x_k}
  auto residual = [&](const Vector& v, Eigen::Index k) -> Vector {
    Vector r = v;
    for (int pass = 0; pass < 2; ++pass) {  // re-orthogonalize once
      r -= Qb.leftCols(k) * (Qb.leftCols(k).transpose() * r);
    }
    return r;
  };
  X.col(0) = B.col(j1) / B.col(j1).norm();
  Qb.col(0) = X.col(0);
  for (Eigen::Index k = 1; k < n; ++k) {
    const Vector Ax = A * X.col(k - 1);
    const double nax = Ax.norm();
    auto rel_residual = [&](const Vector& v) {
      const double nv = v.norm();
      return nv > 0.0 ? residual(v, k).norm() / nv : 0.0;
    };
    // Candidates: u = 0, and u = ±c·e_j with |u| scaled so that B u is comparable to (or ten
    // times) A x. Taking the most independent one keeps X well conditioned, hence F small and
    // the single-input pair well conditioned; u = 0 is kept when it is nearly as good.
    const double rel0 = rel_residual(Ax);
    Vector best_v = Ax;
    Vector best_u = Vector::Zero(m);
    double best_rel = rel0;
    const double s_ref = nax > 0.0 ? nax : 1.0;
    for (Eigen::Index j = 0; j < m; ++j) {
      const double nbj = B.col(j).norm();
      if (nbj == 0.0) continue;
      for (double c : {1.0, -1.0, 10.0, -10.0}) {
        Vector u = Vector::Zero(m);
        u(j) = c * s_ref / nbj;
        const Vector v = Ax + B * u;
        const double rel = rel_residual(v);
        if (rel > best_rel) {
          best_rel = rel;
          best_v = v;
          best_u = u;
        }
      }
    }
    if (rel0 >= keep_zero * best_rel) {
      best_v = Ax;
      best_u.setZero();
      best_rel = rel0;
    }
    if (!(best_rel > 1e-10)) return false;
    const double nu = best_v.norm();
    X.col(k) = best_v / nu;
    Uin.col(k - 1) = best_u;  // F x_{k-1} = u  ⇒  (A + B F) x_{k-1} = ν x_k
    Vector q = residual(X.col(k), k);
    Qb.col(k) = q / q.norm();
  }
  // F X = Uin (F x_n = 0). X is well conditioned by the choice of candidates above.
  F = X.transpose().partialPivLu().solve(Uin.transpose()).transpose();
  return F.allFinite();
}

// Largest relative distance between the eigenvalues of M and the requested poles, matched
// greedily (each request to its nearest unused eigenvalue).
double placement_error(const Matrix& M, const ComplexVector& poles) {
  const ComplexVector got = eig(M);
  const Eigen::Index n = poles.size();
  std::vector<bool> used(static_cast<std::size_t>(n), false);
  double worst = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    double best = std::numeric_limits<double>::infinity();
    Eigen::Index bj = 0;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (used[static_cast<std::size_t>(j)]) continue;
      const double d = std::abs(got(j) - poles(i));
      if (d < best) {
        best = d;
        bj = j;
      }
    }
    used[static_cast<std::size_t>(bj)] = true;
    worst = std::max(worst, best / std::max(std::abs(poles(i)), 1e-300));
  }
  return worst;
}

void check_square_finite(const Matrix& A, const std::string& fn) {
  if (A.rows() == 0 || A.rows() != A.cols()) {
    throw DesignError(fn + ": A must be square and non-empty, got " + dims(A));
  }
  if (!A.allFinite()) throw DesignError(fn + ": A has a non-finite entry");
}

Matrix place_impl(const Matrix& A, const Matrix& B, const ComplexVector& poles,
                  const std::string& fn, const char* bname, const char* pair_name) {
  check_square_finite(A, fn);
  const Eigen::Index n = A.rows();
  if (B.rows() != n || B.cols() == 0) {
    throw DesignError(fn + ": " + bname + " must have " + std::to_string(n) +
                      " rows (rows of A) and at least one column, got " + dims(B));
  }
  if (!B.allFinite()) throw DesignError(fn + ": " + bname + " has a non-finite entry");
  const Poles p = check_poles(poles, n, fn);
  if (!is_controllable(A, B)) throw DesignError(fn + ": " + pair_name);
  if (B.cols() == 1) return ackermann(A, B.col(0), p, fn);
  // Every start column and two candidate policies are tried in a fixed order; the gain that
  // places the poles most accurately wins (ties keep the earlier one), so the result is
  // deterministic.
  Matrix best_K;
  double best_err = std::numeric_limits<double>::infinity();
  for (Eigen::Index j = 0; j < B.cols(); ++j) {
    for (double keep_zero : {0.5, 1.0}) {
      Matrix F;
      if (!heymann(A, B, j, keep_zero, F)) continue;
      Eigen::RowVectorXd k;
      try {
        k = ackermann(A + B * F, B.col(j), p, fn);
      } catch (const DesignError&) {
        continue;
      }
      Matrix K = -F;
      K.row(j) += k;
      if (!K.allFinite()) continue;
      const double err = placement_error(A - B * K, poles);
      if (err < best_err) {
        best_err = err;
        best_K = K;
      }
    }
  }
  if (best_K.size() == 0) throw DesignError(fn + ": " + pair_name);
  return best_K;
}

}  // namespace

PlaceResult place(const Matrix& A, const Matrix& B, const ComplexVector& poles) {
  PlaceResult r;
  r.K = place_impl(A, B, poles, "place", "B",
                   "uncontrollable (A, B): the rank of ctrb(A, B) is below the number of states");
  r.closed_loop_poles = eig(A - B * r.K);
  return r;
}

ObserverResult observer_gain(const Matrix& A, const Matrix& C, const ComplexVector& poles) {
  check_square_finite(A, "observer_gain");
  if (C.cols() != A.rows() || C.rows() == 0) {
    throw DesignError("observer_gain: C must have " + std::to_string(A.rows()) +
                      " columns (rows of A) and at least one row, got " + dims(C));
  }
  ObserverResult r;
  r.L = place_impl(A.transpose(), C.transpose(), poles, "observer_gain", "C^T",
                   "unobservable (A, C): the rank of obsv(A, C) is below the number of states")
            .transpose();
  r.observer_poles = eig(A - r.L * C);
  return r;
}

ReducedObserverResult reduced_order_observer(const Matrix& A, const Matrix& B, int measured,
                                             const ComplexVector& poles) {
  const std::string fn = "reduced_order_observer";
  check_square_finite(A, fn);
  const Eigen::Index n = A.rows();
  if (B.rows() != n) {
    throw DesignError(fn + ": B must have " + std::to_string(n) + " rows (rows of A), got " +
                      dims(B));
  }
  if (!B.allFinite()) throw DesignError(fn + ": B has a non-finite entry");
  if (measured < 1 || measured > n - 1) {
    throw DesignError(fn + ": measured must be in [1, " + std::to_string(n - 1) + "], got " +
                      std::to_string(measured));
  }
  const Eigen::Index p = measured;
  const Eigen::Index q = n - p;
  if (poles.size() != q) {
    throw DesignError(fn + ": poles must have " + std::to_string(q) +
                      " entries (unmeasured states), got " + std::to_string(poles.size()));
  }
  const Matrix A11 = A.topLeftCorner(p, p);
  const Matrix A12 = A.topRightCorner(p, q);
  const Matrix A21 = A.bottomLeftCorner(q, p);
  const Matrix A22 = A.bottomRightCorner(q, q);
  const Matrix B1 = B.topRows(p);
  const Matrix B2 = B.bottomRows(q);
  ReducedObserverResult r;
  r.L = place_impl(A22.transpose(), A12.transpose(), poles, fn, "A12^T",
                   "unobservable (A22, A12): the measured states do not observe the others")
            .transpose();
  r.M = A22 - r.L * A12;
  r.N = B2 - r.L * B1;
  r.P = A21 + r.M * r.L - r.L * A11;
  r.observer_poles = eig(r.M);
  return r;
}

}  // namespace maglev::control
