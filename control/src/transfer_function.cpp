// SISO transfer functions: validation, evaluation, ss2tf, tf2ss, roots and poly.
// Methods:
//  - evaluate: Horner's rule on num and den in complex arithmetic.
//  - ss2tf: the determinant identity of the header, with both determinants taken as
//    characteristic polynomials from eigenvalues (numpy's poly(eig)), which is well conditioned
//    for the small systems here. The rank-one term B·C is scaled by α = ‖A‖/(‖b‖‖c‖) before the
//    difference and the result divided by α, so a tiny or huge input/output scaling does not
//    cancel away the numerator's digits: num = (det(sI − A + α b c) − det(sI − A))/α + D det(sI − A).
//  - tf2ss: controllable canonical form (first row −a₁..−aₙ, ones on the subdiagonal, B = e₁),
//    the same realization as scipy/python-control, so results can be compared one-to-one.
//  - roots: eigenvalues of the companion matrix (numpy.roots), trailing zero coefficients
//    returned as exact zero roots.
//  - poly: repeated multiplication by (s − rᵢ) in complex arithmetic, real part returned after
//    checking that the imaginary parts vanish (the roots were closed under conjugation).
#include "maglev/control/transfer_function.h"

#include <cmath>
#include <string>

namespace maglev::control {

namespace {

// Index of the first nonzero coefficient (size() when all are zero).
Eigen::Index first_nonzero(const Vector& c) {
  Eigen::Index i = 0;
  while (i < c.size() && c(i) == 0.0) ++i;
  return i;
}

std::complex<double> horner(const Vector& c, std::complex<double> s) {
  std::complex<double> acc(0.0, 0.0);
  for (Eigen::Index i = 0; i < c.size(); ++i) acc = acc * s + c(i);
  return acc;
}

Vector charpoly(const Matrix& M) {
  if (M.rows() == 0) return Vector::Ones(1);
  Eigen::EigenSolver<Matrix> es(M, false);
  if (es.info() != Eigen::Success) throw DesignError("ss2tf: eigenvalue computation failed");
  return poly(es.eigenvalues());
}

}  // namespace

void TransferFunction::validate() const {
  if (num.size() == 0) throw DesignError("TransferFunction: num must not be empty");
  if (den.size() == 0) throw DesignError("TransferFunction: den must not be empty");
  if (!num.allFinite()) throw DesignError("TransferFunction: num has a non-finite coefficient");
  if (!den.allFinite()) throw DesignError("TransferFunction: den has a non-finite coefficient");
  if (den(0) == 0.0) {
    throw DesignError("TransferFunction: den must have a nonzero leading coefficient");
  }
  const Eigen::Index num_degree = num.size() - 1 - first_nonzero(num);
  const Eigen::Index den_degree = den.size() - 1;
  if (num_degree > den_degree) {
    throw DesignError("TransferFunction: num has degree " + std::to_string(num_degree) +
                      " above the degree " + std::to_string(den_degree) +
                      " of den (improper transfer function)");
  }
  if (!std::isfinite(dt) || dt < 0.0) {
    throw DesignError("TransferFunction: dt must be finite and >= 0 (0 = continuous), got " +
                      std::to_string(dt));
  }
}

std::complex<double> TransferFunction::evaluate(std::complex<double> s) const {
  return horner(num, s) / horner(den, s);
}

TransferFunction ss2tf(const StateSpace& sys, int input, int output) {
  sys.validate();
  if (input < 0 || input >= sys.inputs()) {
    throw DesignError("ss2tf: input index " + std::to_string(input) + " out of range [0, " +
                      std::to_string(sys.inputs()) + ")");
  }
  if (output < 0 || output >= sys.outputs()) {
    throw DesignError("ss2tf: output index " + std::to_string(output) + " out of range [0, " +
                      std::to_string(sys.outputs()) + ")");
  }
  TransferFunction tf;
  tf.dt = sys.dt;
  const double d = sys.D(output, input);
  const Eigen::Index n = sys.A.rows();
  if (n == 0) {
    tf.num = Vector::Constant(1, d);
    tf.den = Vector::Ones(1);
    return tf;
  }
  const Vector b = sys.B.col(input);
  const Eigen::RowVectorXd c = sys.C.row(output);
  tf.den = charpoly(sys.A);
  const double nbc = b.norm() * c.norm();
  Vector cab = Vector::Zero(n + 1);
  if (nbc > 0.0) {
    const double na = sys.A.norm();
    const double alpha = na > 0.0 ? na / nbc : 1.0 / nbc;
    cab = (charpoly(sys.A - alpha * b * c) - tf.den) / alpha;
    cab(0) = 0.0;  // both polynomials are monic: the difference has degree < n
  }
  tf.num = cab + d * tf.den;
  return tf;
}

StateSpace tf2ss(const TransferFunction& tf) {
  tf.validate();
  const Eigen::Index n = tf.den.size() - 1;
  const double a0 = tf.den(0);
  const Vector a = tf.den / a0;
  // Numerator padded (or stripped of leading zeros) to n + 1 coefficients.
  Vector b = Vector::Zero(n + 1);
  const Eigen::Index lead = first_nonzero(tf.num);
  const Eigen::Index len = tf.num.size() - lead;  // ≤ n + 1 by validate()
  if (len > 0) b.tail(len) = tf.num.tail(len) / a0;
  StateSpace sys;
  sys.dt = tf.dt;
  sys.A = Matrix::Zero(n, n);
  sys.B = Matrix::Zero(n, 1);
  sys.C = Matrix::Zero(1, n);
  sys.D = Matrix::Constant(1, 1, b(0));
  if (n > 0) {
    sys.A.row(0) = -a.tail(n).transpose();
    if (n > 1) sys.A.bottomLeftCorner(n - 1, n - 1).setIdentity();
    sys.B(0, 0) = 1.0;
    sys.C.row(0) = (b.tail(n) - b(0) * a.tail(n)).transpose();
  }
  return sys;
}

ComplexVector roots(const Vector& coefficients) {
  if (!coefficients.allFinite()) throw DesignError("roots: coefficients must be finite");
  const Eigen::Index lead = first_nonzero(coefficients);
  if (lead == coefficients.size()) return ComplexVector(0);
  Eigen::Index last = coefficients.size() - 1;
  Eigen::Index trailing = 0;
  while (last > lead && coefficients(last) == 0.0) {
    --last;
    ++trailing;
  }
  const Vector c = coefficients.segment(lead, last - lead + 1);
  const Eigen::Index deg = c.size() - 1;
  ComplexVector r(deg + trailing);
  if (deg > 0) {
    Matrix comp = Matrix::Zero(deg, deg);
    comp.row(0) = -c.tail(deg).transpose() / c(0);
    if (deg > 1) comp.bottomLeftCorner(deg - 1, deg - 1).setIdentity();
    Eigen::EigenSolver<Matrix> es(comp, false);
    if (es.info() != Eigen::Success) throw DesignError("roots: eigenvalue computation failed");
    r.head(deg) = es.eigenvalues();
  }
  r.tail(trailing).setZero();
  return r;
}

Vector poly(const ComplexVector& roots_in) {
  if (!roots_in.allFinite()) throw DesignError("poly: roots must be finite");
  const Eigen::Index n = roots_in.size();
  ComplexVector c = ComplexVector::Zero(n + 1);
  c(0) = 1.0;
  double bound = 1.0;  // Π(1 + |r|) bounds every coefficient
  for (Eigen::Index k = 0; k < n; ++k) {
    const std::complex<double> r = roots_in(k);
    for (Eigen::Index j = k + 1; j >= 1; --j) c(j) -= r * c(j - 1);
    bound *= 1.0 + std::abs(r);
  }
  const double imag = c.imag().cwiseAbs().maxCoeff();
  if (imag > 1e-9 * bound) {
    throw DesignError("poly: roots are not closed under complex conjugation (the polynomial "
                      "would have complex coefficients)");
  }
  return c.real();
}

}  // namespace maglev::control
