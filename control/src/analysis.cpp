// Structural analysis: controllability/observability matrices, SVD rank, poles and zeros.
// Methods:
//  - ctrb/obsv by the Krylov recursion (each block is A times the previous one), rank by the
//    SVD with numpy's tolerance. is_controllable/is_observable apply the same rank test to the
//    Krylov matrix of the norm-scaled pair (A/‖A‖, B/‖B‖), which has the same rank in exact
//    arithmetic but does not lose small singular values to the growth of ‖A‖^k.
//  - poles: Eigen's real EigenSolver (Hessenberg QR), which returns exact conjugate pairs.
//  - zeros: the finite generalized eigenvalues of the SISO Rosenbrock pencil are computed by
//    deflating its infinite eigenvalues analytically instead of by a QZ run: with D ≠ 0 they are
//    eig(A − B D⁻¹ C); with D = 0 and relative degree r (first nonzero Markov parameter
//    C A^(r−1) B) they are the eigenvalues of the zero dynamics A_z = A − B (C A^(r−1) B)⁻¹ C A^r
//    restricted to its invariant subspace ker[C; CA; ...; CA^(r−1)]. A QZ run would return
//    the r infinite eigenvalues as a Jordan block perturbed to O(eps^(1/r)) and so report
//    spurious large finite zeros for a relative-degree-3 plant such as a maglev.
#include "maglev/control/analysis.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace maglev::control {

namespace {

std::string dims(const Matrix& M) {
  return std::to_string(M.rows()) + "x" + std::to_string(M.cols());
}

void check_square(const Matrix& A, const char* fn) {
  if (A.rows() != A.cols()) {
    throw DesignError(std::string(fn) + ": A must be square, got " + dims(A));
  }
  if (!A.allFinite()) {
    throw DesignError(std::string(fn) + ": A has a non-finite entry");
  }
}

ComplexVector sorted(ComplexVector v) {
  std::sort(v.data(), v.data() + v.size(),
            [](const std::complex<double>& a, const std::complex<double>& b) {
              if (a.real() != b.real()) return a.real() < b.real();
              return a.imag() < b.imag();
            });
  return v;
}

ComplexVector eigenvalues(const Matrix& M) {
  if (M.rows() == 0) return ComplexVector(0);
  Eigen::EigenSolver<Matrix> es(M, false);
  if (es.info() != Eigen::Success) {
    throw DesignError("eigenvalue computation did not converge");
  }
  return es.eigenvalues();
}

}  // namespace

Matrix ctrb(const Matrix& A, const Matrix& B) {
  check_square(A, "ctrb");
  const Eigen::Index n = A.rows();
  if (B.rows() != n) {
    throw DesignError("ctrb: B must have " + std::to_string(n) + " rows (rows of A), got " +
                      dims(B));
  }
  if (!B.allFinite()) throw DesignError("ctrb: B has a non-finite entry");
  const Eigen::Index m = B.cols();
  Matrix W(n, n * m);
  if (n == 0 || m == 0) return W;
  W.leftCols(m) = B;
  for (Eigen::Index k = 1; k < n; ++k) {
    W.middleCols(k * m, m) = A * W.middleCols((k - 1) * m, m);
  }
  return W;
}

Matrix obsv(const Matrix& A, const Matrix& C) {
  check_square(A, "obsv");
  const Eigen::Index n = A.rows();
  if (C.cols() != n) {
    throw DesignError("obsv: C must have " + std::to_string(n) + " columns (rows of A), got " +
                      dims(C));
  }
  if (!C.allFinite()) throw DesignError("obsv: C has a non-finite entry");
  const Eigen::Index p = C.rows();
  Matrix O(n * p, n);
  if (n == 0 || p == 0) return O;
  O.topRows(p) = C;
  for (Eigen::Index k = 1; k < n; ++k) {
    O.middleRows(k * p, p) = O.middleRows((k - 1) * p, p) * A;
  }
  return O;
}

int matrix_rank(const Matrix& M) {
  if (M.size() == 0) return 0;
  if (!M.allFinite()) throw DesignError("matrix_rank: M has a non-finite entry");
  Eigen::JacobiSVD<Matrix> svd(M);
  const Vector& s = svd.singularValues();
  const double tol = static_cast<double>(std::max(M.rows(), M.cols())) * s(0) *
                     std::numeric_limits<double>::epsilon();
  int r = 0;
  for (Eigen::Index i = 0; i < s.size(); ++i) {
    if (s(i) > tol) ++r;
  }
  return r;
}

// The rank of ctrb(A, B) equals that of ctrb(A/α, B/β) for any α, β > 0; with α = ‖A‖ and
// β = ‖B‖ the Krylov blocks keep comparable norms, so the SVD rank test is not fooled by the
// growth ‖A‖^k of a fast (or decay of a slow) system.
bool is_controllable(const Matrix& A, const Matrix& B) {
  static_cast<void>(ctrb(A, B));  // validates sizes and finiteness
  if (A.rows() == 0) return true;
  const double na = A.norm();
  const double nb = B.norm();
  if (nb == 0.0) return false;
  const Matrix W = ctrb(na > 0.0 ? Matrix(A / na) : A, B / nb);
  return matrix_rank(W) == A.rows();
}

bool is_observable(const Matrix& A, const Matrix& C) {
  return is_controllable(A.transpose(), C.transpose());
}

ComplexVector poles(const StateSpace& sys) {
  sys.validate();
  return sorted(eigenvalues(sys.A));
}

ComplexVector zeros(const StateSpace& sys) {
  sys.validate();
  if (sys.inputs() != 1 || sys.outputs() != 1) {
    throw DesignError("zeros: the system must be SISO (1 input, 1 output), got " +
                      std::to_string(sys.inputs()) + " inputs and " +
                      std::to_string(sys.outputs()) + " outputs");
  }
  const Eigen::Index n = sys.A.rows();
  if (n == 0) return ComplexVector(0);
  const Matrix& A = sys.A;
  const Matrix& B = sys.B;
  const Matrix& C = sys.C;
  const double d = sys.D(0, 0);
  const double nb = B.norm();
  const double nc = C.norm();
  const double na = A.norm();
  const double eps = std::numeric_limits<double>::epsilon();

  // Feed-through: the pencil is regular with exactly n finite eigenvalues.
  if (std::abs(d) > 16.0 * eps * nb * nc) {
    return sorted(eigenvalues(A - B * C / d));
  }

  // Relative degree r: first Markov parameter C A^(r-1) B that is not zero to rounding.
  Matrix CAk = C;  // C A^(k)
  int r = 0;
  double markov = 0.0;
  double scale = nc * nb;
  for (Eigen::Index k = 1; k <= n; ++k) {
    const double mk = (CAk * B)(0, 0);
    if (std::abs(mk) > 1e-10 * scale) {
      r = static_cast<int>(k);
      markov = mk;
      break;
    }
    CAk = CAk * A;
    scale *= std::max(na, std::numeric_limits<double>::min());
  }
  if (r == 0) return ComplexVector(0);  // G ≡ 0: the pencil is singular, no isolated zeros
  if (r == n) return ComplexVector(0);  // no finite zeros
  // CAk now is C A^(r-1).
  Matrix Or(r, n);
  Matrix row = C;
  for (int k = 0; k < r; ++k) {
    Or.row(k) = row;
    row = row * A;
  }
  // row = C A^r
  const Matrix Az = A - B * row / markov;
  Eigen::JacobiSVD<Matrix> svd(Or, Eigen::ComputeFullV);
  const Matrix V = svd.matrixV().rightCols(n - r);
  const Matrix Zr = V.transpose() * Az * V;
  return sorted(eigenvalues(Zr));
}

}  // namespace maglev::control
