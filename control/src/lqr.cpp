// LQR design and the Riccati / Lyapunov equations behind it.
// Methods (chosen for small, possibly badly scaled systems, n ≲ 12, with Eigen only — Eigen has
// no ordered real Schur form, so the classical Schur/Laub method is not available):
//  - lyap/dlyap: Bartels–Stewart on the complex Schur form A = U T Uᴴ. The transformed equation
//    is triangular and is solved column by column (O(n³)); it is unsolvable exactly when the
//    triangular systems are singular (λᵢ + conj λⱼ = 0, resp. λᵢ conj λⱼ = 1), which is detected
//    from the diagonal of T and reported instead of returning garbage.
//  - care: the matrix sign function of the Hamiltonian [A −G; −Q −Aᵀ] (G = B R⁻¹ Bᵀ), by the
//    Newton iteration Z ← (cZ + (cZ)⁻¹)/2 with determinant scaling c = |det Z|^(−1/2n) until the
//    iteration is close, then unscaled for quadratic convergence. The stable invariant subspace
//    [I; X] comes from the least-squares solve [W₁₂; W₂₂ + I] X = −[W₁₁ + I; W₂₁] (Roberts).
//    The result is then polished by Newton–Kleinman steps in residual form
//    (A − GX)ᵀΔ + Δ(A − GX) = −Res(X), which brings the residual to rounding level.
//  - dare: the structured doubling algorithm (Chu, Fan, Lin 2005), which needs no A⁻¹ (so a
//    singular A is fine) and converges quadratically; polished by Hewer/Newton steps in residual
//    form (A − BK)ᵀΔ(A − BK) − Δ = −Res(X).
//  - cross term N: u = v − R⁻¹Nᵀx turns the problem into one without N with
//    A − B R⁻¹ Nᵀ and Q − N R⁻¹ Nᵀ; the Riccati solution is unchanged.
//  - existence: explicit PBH tests (stabilizability of (A, B) on the closed unstable region;
//    modes on the stability boundary unobservable from Q) give messages naming the mode; the
//    solution is finally checked to be stabilizing and to have a small residual.
#include "maglev/control/lqr.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <sstream>
#include <string>

namespace maglev::control {

namespace {

using cd = std::complex<double>;

constexpr double kEps = std::numeric_limits<double>::epsilon();

std::string dims(const Matrix& M) {
  return std::to_string(M.rows()) + "x" + std::to_string(M.cols());
}

std::string to_string(cd z) {
  std::ostringstream os;
  os.precision(6);
  os << z.real();
  if (z.imag() != 0.0) os << (z.imag() < 0 ? " - " : " + ") << std::abs(z.imag()) << "j";
  return os.str();
}

Matrix sym(const Matrix& M) { return 0.5 * (M + M.transpose()); }

ComplexVector eig(const Matrix& M) {
  if (M.rows() == 0) return ComplexVector(0);
  Eigen::EigenSolver<Matrix> es(M, false);
  if (es.info() != Eigen::Success) throw DesignError("eigenvalue computation did not converge");
  return es.eigenvalues();
}

// ---- Lyapunov / Stein equations via the complex Schur form ---------------------------------

struct Schur {
  ComplexMatrix U, T;
};

Schur complex_schur(const Matrix& A) {
  Eigen::ComplexSchur<ComplexMatrix> cs(A.cast<cd>());
  if (cs.info() != Eigen::Success) throw DesignError("Schur decomposition did not converge");
  return {cs.matrixU(), cs.matrixT()};
}

// A X + X Aᵀ + Q = 0. Returns false when (nearly) singular.
bool solve_lyap(const Matrix& A, const Matrix& Q, Matrix& X) {
  const Eigen::Index n = A.rows();
  if (n == 0) {
    X = Matrix(0, 0);
    return true;
  }
  const Schur s = complex_schur(A);
  const double tol = 1e-12 * A.norm();
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) {
      if (std::abs(s.T(i, i) + std::conj(s.T(j, j))) <= tol) return false;
    }
  }
  const ComplexMatrix F = s.U.adjoint() * Q.cast<cd>() * s.U;
  ComplexMatrix Y = ComplexMatrix::Zero(n, n);
  const ComplexMatrix I = ComplexMatrix::Identity(n, n);
  for (Eigen::Index j = n - 1; j >= 0; --j) {
    Eigen::VectorXcd rhs = -F.col(j);
    for (Eigen::Index l = j + 1; l < n; ++l) rhs -= std::conj(s.T(j, l)) * Y.col(l);
    const ComplexMatrix M = s.T + std::conj(s.T(j, j)) * I;
    Y.col(j) = M.triangularView<Eigen::Upper>().solve(rhs);
  }
  X = (s.U * Y * s.U.adjoint()).real();
  return X.allFinite();
}

// A X Aᵀ − X + Q = 0. Returns false when (nearly) singular.
bool solve_dlyap(const Matrix& A, const Matrix& Q, Matrix& X) {
  const Eigen::Index n = A.rows();
  if (n == 0) {
    X = Matrix(0, 0);
    return true;
  }
  const Schur s = complex_schur(A);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) {
      const cd p = s.T(i, i) * std::conj(s.T(j, j));
      if (std::abs(1.0 - p) <= 1e-12 * std::max(1.0, std::abs(p))) return false;
    }
  }
  const ComplexMatrix F = s.U.adjoint() * Q.cast<cd>() * s.U;
  ComplexMatrix Y = ComplexMatrix::Zero(n, n);
  ComplexMatrix TY = ComplexMatrix::Zero(n, n);  // columns T·y_l, filled as they are known
  const ComplexMatrix I = ComplexMatrix::Identity(n, n);
  for (Eigen::Index j = n - 1; j >= 0; --j) {
    Eigen::VectorXcd rhs = -F.col(j);
    for (Eigen::Index l = j + 1; l < n; ++l) rhs -= std::conj(s.T(j, l)) * TY.col(l);
    const ComplexMatrix M = std::conj(s.T(j, j)) * s.T - I;
    Y.col(j) = M.triangularView<Eigen::Upper>().solve(rhs);
    TY.col(j) = s.T.triangularView<Eigen::Upper>() * Y.col(j);
  }
  X = (s.U * Y * s.U.adjoint()).real();
  return X.allFinite();
}

void check_lyap_args(const Matrix& A, const Matrix& Q, const char* fn) {
  if (A.rows() != A.cols()) {
    throw DesignError(std::string(fn) + ": A must be square, got " + dims(A));
  }
  if (Q.rows() != A.rows() || Q.cols() != A.rows()) {
    throw DesignError(std::string(fn) + ": Q must be " + dims(A) + " (the size of A), got " +
                      dims(Q));
  }
  if (!A.allFinite()) throw DesignError(std::string(fn) + ": A has a non-finite entry");
  if (!Q.allFinite()) throw DesignError(std::string(fn) + ": Q has a non-finite entry");
}

bool is_symmetric(const Matrix& M) {
  return (M - M.transpose()).norm() <= 1e-10 * M.norm();
}

// ---- Riccati problem set-up ------------------------------------------------------------------

struct Problem {
  Matrix A;      // original A
  Matrix B;
  Matrix R;      // symmetrized
  Matrix N;      // n×m (zeros when not given)
  Matrix Abar;   // A − B R⁻¹ Nᵀ
  Matrix Qbar;   // Q − N R⁻¹ Nᵀ (symmetrized)
  Matrix G;      // B R⁻¹ Bᵀ (symmetrized)
};

Problem setup(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R, const Matrix& N,
              const char* fn) {
  const std::string f(fn);
  if (A.rows() == 0 || A.rows() != A.cols()) {
    throw DesignError(f + ": A must be square and non-empty, got " + dims(A));
  }
  const Eigen::Index n = A.rows();
  if (B.rows() != n || B.cols() == 0) {
    throw DesignError(f + ": B must have " + std::to_string(n) +
                      " rows (rows of A) and at least one column, got " + dims(B));
  }
  const Eigen::Index m = B.cols();
  if (Q.rows() != n || Q.cols() != n) {
    throw DesignError(f + ": Q must be " + std::to_string(n) + "x" + std::to_string(n) +
                      " (states x states), got " + dims(Q));
  }
  if (R.rows() != m || R.cols() != m) {
    throw DesignError(f + ": R must be " + std::to_string(m) + "x" + std::to_string(m) +
                      " (inputs x inputs), got " + dims(R));
  }
  const bool has_n = N.size() != 0 || N.rows() != 0 || N.cols() != 0;
  if (has_n && (N.rows() != n || N.cols() != m)) {
    throw DesignError(f + ": N must be " + std::to_string(n) + "x" + std::to_string(m) +
                      " (states x inputs) or empty, got " + dims(N));
  }
  if (!A.allFinite()) throw DesignError(f + ": A has a non-finite entry");
  if (!B.allFinite()) throw DesignError(f + ": B has a non-finite entry");
  if (!Q.allFinite()) throw DesignError(f + ": Q has a non-finite entry");
  if (!R.allFinite()) throw DesignError(f + ": R has a non-finite entry");
  if (has_n && !N.allFinite()) throw DesignError(f + ": N has a non-finite entry");
  if (!is_symmetric(Q)) throw DesignError(f + ": Q must be symmetric");
  if (!is_symmetric(R)) throw DesignError(f + ": R must be symmetric");

  Problem p;
  p.A = A;
  p.B = B;
  p.R = sym(R);
  p.N = has_n ? N : Matrix::Zero(n, m);

  Eigen::SelfAdjointEigenSolver<Matrix> re(p.R, Eigen::EigenvaluesOnly);
  const double rmin = re.eigenvalues().minCoeff();
  const double rmax = re.eigenvalues().cwiseAbs().maxCoeff();
  if (!(rmin > 16.0 * static_cast<double>(m) * kEps * rmax)) {
    std::ostringstream os;
    os << f << ": R must be positive definite (smallest eigenvalue " << rmin << ")";
    throw DesignError(os.str());
  }
  const Eigen::LLT<Matrix> llt(p.R);
  const Matrix RinvBt = llt.solve(B.transpose());   // R⁻¹ Bᵀ
  const Matrix RinvNt = llt.solve(p.N.transpose());  // R⁻¹ Nᵀ
  p.G = sym(B * RinvBt);
  p.Abar = A - B * RinvNt;
  const Matrix NRN = sym(p.N * RinvNt);
  p.Qbar = sym(Q) - NRN;
  Eigen::SelfAdjointEigenSolver<Matrix> qe(p.Qbar, Eigen::EigenvaluesOnly);
  const double qmin = qe.eigenvalues().minCoeff();
  if (qmin < -1e-10 * (Q.norm() + NRN.norm())) {
    std::ostringstream os;
    os << f << ": " << (has_n ? "Q - N R^-1 N^T" : "Q")
       << " must be positive semi-definite (smallest eigenvalue " << qmin << ")";
    throw DesignError(os.str());
  }
  return p;
}

double smallest_singular_value(const ComplexMatrix& M) {
  Eigen::JacobiSVD<ComplexMatrix> svd(M);
  return svd.singularValues()(svd.singularValues().size() - 1);
}

// PBH tests. `unstable(λ)` selects the modes that must be controllable; `boundary(λ)` the modes
// that must be observable from Q.
template <class Unstable, class Boundary>
void check_existence(const Problem& p, const char* fn, Unstable unstable, Boundary boundary) {
  const Eigen::Index n = p.A.rows();
  const Eigen::Index m = p.B.cols();
  const double na = p.Abar.norm() > 0.0 ? p.Abar.norm() : 1.0;
  const double nb = p.B.norm();
  const double nq = p.Qbar.norm();
  const ComplexVector lam = eig(p.Abar);
  const ComplexMatrix Ac = p.Abar.cast<cd>();
  for (Eigen::Index k = 0; k < lam.size(); ++k) {
    const cd l = lam(k);
    const ComplexMatrix shifted = Ac - l * ComplexMatrix::Identity(n, n);
    if (unstable(l)) {
      ComplexMatrix M(n, n + m);
      M.leftCols(n) = shifted;
      M.rightCols(m) = (nb > 0.0 ? na / nb : 1.0) * p.B.cast<cd>();
      if (smallest_singular_value(M) <= 1e-8 * na) {
        throw DesignError(std::string(fn) + ": (A, B) is not stabilizable: the mode " +
                          to_string(l) + " is not stable and not controllable");
      }
    }
    if (boundary(l)) {
      ComplexMatrix M(2 * n, n);
      M.topRows(n) = shifted;
      M.bottomRows(n) = (nq > 0.0 ? na / nq : 1.0) * p.Qbar.cast<cd>();
      if (nq == 0.0 || smallest_singular_value(M) <= 1e-8 * na) {
        throw DesignError(std::string(fn) + ": no stabilizing solution: the mode " +
                          to_string(l) +
                          " lies on the stability boundary and is unobservable from Q");
      }
    }
  }
}

// ---- CARE --------------------------------------------------------------------------------

Matrix care_residual(const Matrix& A, const Matrix& G, const Matrix& Q, const Matrix& X) {
  return sym(A.transpose() * X + X * A - X * G * X + Q);
}

Matrix solve_care(const Problem& p, const char* fn) {
  const double axis_tol = std::sqrt(kEps) * std::max(1.0, p.Abar.norm());
  check_existence(
      p, fn, [&](cd l) { return l.real() >= -axis_tol; },
      [&](cd l) { return std::abs(l.real()) <= axis_tol; });

  const Eigen::Index n = p.A.rows();
  const Matrix& A = p.Abar;
  const Matrix& G = p.G;
  const Matrix& Q = p.Qbar;
  const std::string nosol = std::string(fn) +
                            ": no stabilizing solution (the Hamiltonian has eigenvalues on or "
                            "too near the imaginary axis)";

  Matrix Z(2 * n, 2 * n);
  Z << A, -G, -Q, -A.transpose();
  const double dim = static_cast<double>(2 * n);
  bool scale = true;
  bool converged = false;
  double prev = std::numeric_limits<double>::infinity();
  double diff = std::numeric_limits<double>::infinity();
  for (int it = 0; it < 200; ++it) {
    const Eigen::PartialPivLU<Matrix> lu(Z);
    const Matrix U = lu.matrixLU();
    double logdet = 0.0;
    for (Eigen::Index i = 0; i < U.rows(); ++i) {
      const double u = std::abs(U(i, i));
      if (!(u > 0.0) || !std::isfinite(u)) throw DesignError(nosol);
      logdet += std::log(u);
    }
    const Matrix Zinv = lu.inverse();
    if (!Zinv.allFinite()) throw DesignError(nosol);
    const double c = scale ? std::exp(-logdet / dim) : 1.0;
    const Matrix Zn = 0.5 * (c * Z + Zinv / c);
    diff = (Zn - Z).lpNorm<1>() / Zn.lpNorm<1>();
    Z = Zn;
    if (diff < 1e-2) scale = false;
    if (diff <= 1e-13 || (diff < 1e-8 && diff >= prev)) {
      converged = true;
      break;
    }
    prev = diff;
  }
  // A sign iteration that stagnates at a modest accuracy is still a good starting point for the
  // Newton refinement; the residual and stability checks below decide.
  if (!converged && !(diff < 1e-6)) throw DesignError(nosol);

  const Matrix I = Matrix::Identity(n, n);
  Matrix lhs(2 * n, n), rhs(2 * n, n);
  lhs << Z.topRightCorner(n, n), Z.bottomRightCorner(n, n) + I;
  rhs << Z.topLeftCorner(n, n) + I, Z.bottomLeftCorner(n, n);
  const Eigen::ColPivHouseholderQR<Matrix> qr(lhs);
  if (qr.rank() < n) {
    throw DesignError(std::string(fn) +
                      ": no stabilizing solution (the stable invariant subspace of the "
                      "Hamiltonian is not a graph; (A, B) not stabilizable?)");
  }
  Matrix X = sym(qr.solve(-rhs));
  if (!X.allFinite()) throw DesignError(nosol);

  // Newton–Kleinman refinement in residual form.
  Matrix Res = care_residual(A, G, Q, X);
  double rn = Res.norm();
  for (int it = 0; it < 20 && rn > 0.0; ++it) {
    const Matrix Ac = A - G * X;
    Matrix D;
    if (!solve_lyap(Ac.transpose(), Res, D)) break;
    const Matrix Xn = sym(X + D);
    const Matrix Rn = care_residual(A, G, Q, Xn);
    const double rnn = Rn.norm();
    if (!(rnn < rn)) break;
    X = Xn;
    Res = Rn;
    rn = rnn;
  }

  const ComplexVector cl = eig(A - G * X);
  if (cl.real().maxCoeff() >= 0.0) {
    throw DesignError(std::string(fn) +
                      ": no stabilizing solution (the solution found does not stabilize A - B K)");
  }
  // Rounding level of the residual: every term is formed in floating point, so the attainable
  // residual is ε times the norm products (for a barely controllable mode ‖X‖ is huge and
  // ε‖X‖²‖G‖ dominates). Only a residual far above that means failure.
  const double nx = X.norm();
  const double scale_r = Q.norm() + 2.0 * A.norm() * nx + G.norm() * nx * nx;
  if (rn > 1e-8 * std::max(scale_r, std::numeric_limits<double>::min())) {
    std::ostringstream os;
    os << fn << ": the Riccati solution did not converge (relative residual "
       << rn / scale_r << ")";
    throw DesignError(os.str());
  }
  return X;
}

// ---- DARE --------------------------------------------------------------------------------

Matrix dare_residual(const Problem& p, const Matrix& X, Matrix* K) {
  const Matrix& A = p.Abar;
  const Matrix& B = p.B;
  const Matrix BtX = B.transpose() * X;
  const Matrix Rk = sym(p.R + BtX * B);
  const Matrix Kb = Rk.ldlt().solve(BtX * A);
  if (K != nullptr) *K = Kb;
  return sym(A.transpose() * X * A - (BtX * A).transpose() * Kb + p.Qbar - X);
}

Matrix solve_dare(const Problem& p, const char* fn) {
  const double circle_tol = std::sqrt(kEps) * std::max(1.0, p.Abar.norm());
  check_existence(
      p, fn, [&](cd l) { return std::abs(l) >= 1.0 - circle_tol; },
      [&](cd l) { return std::abs(std::abs(l) - 1.0) <= circle_tol; });

  const Eigen::Index n = p.A.rows();
  const std::string nosol = std::string(fn) +
                            ": no stabilizing solution (the symplectic pencil has eigenvalues on "
                            "or too near the unit circle)";
  const Matrix I = Matrix::Identity(n, n);
  Matrix Ak = p.Abar;
  Matrix Gk = p.G;
  Matrix Hk = p.Qbar;
  bool converged = false;
  double rel_step = std::numeric_limits<double>::infinity();
  for (int it = 0; it < 200; ++it) {
    const Eigen::PartialPivLU<Matrix> lu(I + Gk * Hk);
    const Matrix WA = lu.solve(Ak);  // (I + G H)⁻¹ A
    const Matrix WG = lu.solve(Gk);  // (I + G H)⁻¹ G
    const Matrix Hn = sym(Hk + Ak.transpose() * Hk * WA);
    const Matrix Gn = sym(Gk + Ak * WG * Ak.transpose());
    const Matrix An = Ak * WA;
    if (!Hn.allFinite() || !Gn.allFinite() || !An.allFinite()) throw DesignError(nosol);
    const double dh = (Hn - Hk).norm();
    Ak = An;
    Gk = Gn;
    Hk = Hn;
    rel_step = dh / std::max(Hk.norm(), std::numeric_limits<double>::min());
    if (dh <= 1e-15 * Hk.norm() || Ak.norm() <= kEps * p.Abar.norm()) {
      converged = true;
      break;
    }
  }
  if (!converged && !(rel_step < 1e-8)) throw DesignError(nosol);
  Matrix X = Hk;

  // Hewer/Newton refinement in residual form.
  Matrix K;
  Matrix Res = dare_residual(p, X, &K);
  double rn = Res.norm();
  for (int it = 0; it < 20 && rn > 0.0; ++it) {
    const Matrix Ac = p.Abar - p.B * K;
    Matrix D;
    if (!solve_dlyap(Ac.transpose(), Res, D)) break;
    const Matrix Xn = sym(X + D);
    Matrix Kn;
    const Matrix Rn = dare_residual(p, Xn, &Kn);
    const double rnn = Rn.norm();
    if (!(rnn < rn)) break;
    X = Xn;
    K = Kn;
    Res = Rn;
    rn = rnn;
  }
  const ComplexVector cl = eig(p.Abar - p.B * K);
  if (cl.cwiseAbs().maxCoeff() >= 1.0) {
    throw DesignError(std::string(fn) +
                      ": no stabilizing solution (the solution found does not stabilize A - B K)");
  }
  // Rounding level of the residual (see solve_care).
  const double nx = X.norm();
  const double na2 = p.Abar.squaredNorm();
  const double scale_r = p.Qbar.norm() + nx + na2 * nx + na2 * nx * nx * p.G.norm();
  if (rn > 1e-8 * std::max(scale_r, std::numeric_limits<double>::min())) {
    std::ostringstream os;
    os << fn << ": the Riccati solution did not converge (relative residual "
       << rn / scale_r << ")";
    throw DesignError(os.str());
  }
  return X;
}

}  // namespace

LqrResult lqr(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
              const Matrix& N) {
  const Problem p = setup(A, B, Q, R, N, "lqr");
  LqrResult r;
  r.S = solve_care(p, "lqr");
  r.K = p.R.llt().solve(B.transpose() * r.S + p.N.transpose());
  r.closed_loop_poles = eig(A - B * r.K);
  return r;
}

LqrResult dlqr(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
               const Matrix& N) {
  const Problem p = setup(A, B, Q, R, N, "dlqr");
  LqrResult r;
  r.S = solve_dare(p, "dlqr");
  const Matrix BtS = B.transpose() * r.S;
  r.K = sym(p.R + BtS * B).ldlt().solve(BtS * A + p.N.transpose());
  r.closed_loop_poles = eig(A - B * r.K);
  return r;
}

Matrix care(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R, const Matrix& N) {
  return solve_care(setup(A, B, Q, R, N, "care"), "care");
}

Matrix dare(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R, const Matrix& N) {
  return solve_dare(setup(A, B, Q, R, N, "dare"), "dare");
}

Matrix lyap(const Matrix& A, const Matrix& Q) {
  check_lyap_args(A, Q, "lyap");
  Matrix X;
  if (!solve_lyap(A, Q, X)) {
    throw DesignError(
        "lyap: no unique solution: A and -A share an eigenvalue (A X + X A^T + Q = 0)");
  }
  if (is_symmetric(Q)) X = sym(X);
  return X;
}

Matrix dlyap(const Matrix& A, const Matrix& Q) {
  check_lyap_args(A, Q, "dlyap");
  Matrix X;
  if (!solve_dlyap(A, Q, X)) {
    throw DesignError(
        "dlyap: no unique solution: A has a reciprocal eigenvalue pair (A X A^T - X + Q = 0)");
  }
  if (is_symmetric(Q)) X = sym(X);
  return X;
}

}  // namespace maglev::control
