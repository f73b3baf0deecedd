// Frequency response and stability margins of SISO systems.
// Methods:
//  - freqresp: state space evaluated directly as C (xI − A)⁻¹ B + D with one complex LU solve
//    per frequency (x = jω or e^(jω dt)); no transfer-function conversion, so no loss of
//    accuracy from polynomial coefficients. Transfer functions by Horner. The phase is unwrapped
//    along the given ω by adding the multiple of 360° closest to the previous value.
//  - margin: a dense logarithmic grid (1000 points per decade) from 10⁻³ × the smallest to
//    10³ × the largest pole/zero frequency (Nyquist for discrete loops), extended by decades
//    while an integrator-like asymptote still has to cross |L| = 1, plus extra points clustered
//    around lightly damped poles and zeros so that sharp resonances are not stepped over.
//    Sign changes of Im L (phase crossover when Re L < 0 there) and of |L| − 1 (gain crossover)
//    are bracketed on the grid and bisected to rounding level. Sign changes of Im L through a
//    pole are rejected because |Im L| does not vanish there. Frequencies at ω = 0 (static gain)
//    are not crossovers, as in python-control; the Nyquist frequency of a discrete loop is,
//    when L(−1) < 0.
#include "maglev/control/frequency_response.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

namespace maglev::control {

namespace {

using cd = std::complex<double>;

constexpr double kPi = std::numbers::pi;

// The point on the stability boundary for ω: jω, or e^(jω dt) (exactly −1 at Nyquist).
cd boundary_point(double omega, double dt) {
  if (dt <= 0.0) return {0.0, omega};
  if (omega == kPi / dt) return {-1.0, 0.0};
  return std::polar(1.0, omega * dt);
}

void check_omega(const Vector& w, double dt) {
  for (Eigen::Index k = 0; k < w.size(); ++k) {
    const double o = w(k);
    if (!std::isfinite(o) || o < 0.0) {
      throw DesignError("freqresp: omega_rad_s must be finite and >= 0, got " +
                        std::to_string(o) + " at index " + std::to_string(k));
    }
    if (dt > 0.0 && o > (kPi / dt) * (1.0 + 1e-12)) {
      throw DesignError("freqresp: omega_rad_s[" + std::to_string(k) + "] = " +
                        std::to_string(o) + " is above the Nyquist frequency pi/dt = " +
                        std::to_string(kPi / dt));
    }
  }
}

FrequencyResponse finish(const Vector& w, const std::vector<cd>& g) {
  FrequencyResponse r;
  const Eigen::Index n = w.size();
  r.omega_rad_s = w;
  r.magnitude.resize(n);
  r.magnitude_dB.resize(n);
  r.phase_deg.resize(n);
  double prev = 0.0;
  for (Eigen::Index k = 0; k < n; ++k) {
    const cd v = g[static_cast<std::size_t>(k)];
    r.magnitude(k) = std::abs(v);
    r.magnitude_dB(k) = 20.0 * std::log10(r.magnitude(k));
    double ph = std::arg(v) * 180.0 / kPi;
    if (k > 0) ph += 360.0 * std::round((prev - ph) / 360.0);
    r.phase_deg(k) = ph;
    prev = ph;
  }
  return r;
}

std::string at_pole(double o) {
  return "freqresp: omega = " + std::to_string(o) +
         " rad/s is at a pole on the stability boundary (infinite response)";
}

cd eval_tf(const TransferFunction& tf, cd x) {
  cd n(0.0, 0.0), d(0.0, 0.0);
  for (Eigen::Index i = 0; i < tf.num.size(); ++i) n = n * x + tf.num(i);
  for (Eigen::Index i = 0; i < tf.den.size(); ++i) d = d * x + tf.den(i);
  return n / d;
}

// Characteristic frequency and damping of a pole or zero.
struct Mode {
  double w;
  double zeta;
};

void add_modes(const ComplexVector& r, double dt, std::vector<Mode>& out) {
  for (Eigen::Index i = 0; i < r.size(); ++i) {
    cd s = r(i);
    if (dt > 0.0) {
      if (std::abs(s) == 0.0) continue;
      s = std::log(s) / dt;
    }
    const double w = std::abs(s);
    if (w > 0.0 && std::isfinite(w)) out.push_back({w, std::abs(s.real()) / w});
  }
}

double bisect(double a, double b, const auto& f) {
  double fa = f(a);
  for (int it = 0; it < 300; ++it) {
    const double m = (a > 0.0) ? std::sqrt(a * b) : 0.5 * (a + b);
    if (!(m > a && m < b)) break;
    const double fm = f(m);
    if (fm == 0.0) return m;
    if ((fm < 0.0) == (fa < 0.0)) {
      a = m;
      fa = fm;
    } else {
      b = m;
    }
    if (b - a <= 4.0 * std::numeric_limits<double>::epsilon() * b) break;
  }
  return std::sqrt(a * b);
}

void push_unique(std::vector<double>& v, double w) {
  for (double x : v) {
    if (std::abs(x - w) <= 1e-9 * std::max(x, w)) return;
  }
  v.push_back(w);
}

}  // namespace

FrequencyResponse freqresp(const StateSpace& sys, const Vector& omega_rad_s, int input,
                           int output) {
  sys.validate();
  if (input < 0 || input >= sys.inputs()) {
    throw DesignError("freqresp: input index " + std::to_string(input) + " out of range [0, " +
                      std::to_string(sys.inputs()) + ")");
  }
  if (output < 0 || output >= sys.outputs()) {
    throw DesignError("freqresp: output index " + std::to_string(output) + " out of range [0, " +
                      std::to_string(sys.outputs()) + ")");
  }
  check_omega(omega_rad_s, sys.dt);
  const Eigen::Index n = sys.A.rows();
  const ComplexMatrix A = sys.A.cast<cd>();
  const Eigen::VectorXcd b = sys.B.col(input).cast<cd>();
  const Eigen::RowVectorXcd c = sys.C.row(output).cast<cd>();
  const double d = sys.D(output, input);
  std::vector<cd> g;
  g.reserve(static_cast<std::size_t>(omega_rad_s.size()));
  for (Eigen::Index k = 0; k < omega_rad_s.size(); ++k) {
    if (n == 0) {
      g.emplace_back(d, 0.0);
      continue;
    }
    const cd x = boundary_point(omega_rad_s(k), sys.dt);
    const ComplexMatrix M = x * ComplexMatrix::Identity(n, n) - A;
    const Eigen::PartialPivLU<ComplexMatrix> lu(M);
    if (!(lu.rcond() > 16.0 * std::numeric_limits<double>::epsilon())) {
      throw DesignError(at_pole(omega_rad_s(k)));
    }
    const cd v = (c * lu.solve(b))(0) + d;
    if (!std::isfinite(v.real()) || !std::isfinite(v.imag())) {
      throw DesignError(at_pole(omega_rad_s(k)));
    }
    g.push_back(v);
  }
  return finish(omega_rad_s, g);
}

FrequencyResponse freqresp(const TransferFunction& tf, const Vector& omega_rad_s) {
  tf.validate();
  check_omega(omega_rad_s, tf.dt);
  std::vector<cd> g;
  g.reserve(static_cast<std::size_t>(omega_rad_s.size()));
  for (Eigen::Index k = 0; k < omega_rad_s.size(); ++k) {
    const cd x = boundary_point(omega_rad_s(k), tf.dt);
    cd den(0.0, 0.0);
    double scale = 0.0;
    const double ax = std::abs(x);
    for (Eigen::Index i = 0; i < tf.den.size(); ++i) {
      den = den * x + tf.den(i);
      scale = scale * ax + std::abs(tf.den(i));
    }
    if (!(std::abs(den) > 16.0 * std::numeric_limits<double>::epsilon() * scale)) {
      throw DesignError(at_pole(omega_rad_s(k)));
    }
    const cd v = eval_tf(tf, x);
    if (!std::isfinite(v.real()) || !std::isfinite(v.imag())) {
      throw DesignError(at_pole(omega_rad_s(k)));
    }
    g.push_back(v);
  }
  return finish(omega_rad_s, g);
}

Vector logspace(double lo, double hi, int n) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    throw DesignError("logspace: lo and hi must be finite");
  }
  if (n < 1) throw DesignError("logspace: n must be >= 1, got " + std::to_string(n));
  Vector w(n);
  if (n == 1) {
    w(0) = std::pow(10.0, lo);
    return w;
  }
  const double step = (hi - lo) / static_cast<double>(n - 1);
  for (int i = 0; i < n; ++i) w(i) = std::pow(10.0, lo + step * static_cast<double>(i));
  w(n - 1) = std::pow(10.0, hi);
  return w;
}

Margins margin(const TransferFunction& loop) {
  loop.validate();
  const double dt = loop.dt;
  const bool discrete = dt > 0.0;
  const double nyquist = discrete ? kPi / dt : std::numeric_limits<double>::infinity();
  auto L = [&](double w) { return eval_tf(loop, boundary_point(w, dt)); };

  std::vector<Mode> modes;
  add_modes(roots(loop.num), dt, modes);
  add_modes(roots(loop.den), dt, modes);
  double wmin = std::numeric_limits<double>::infinity();
  double wmax = 0.0;
  for (const Mode& m : modes) {
    if (discrete && m.w < 1e-9 * nyquist) continue;  // a root at z = 1 to rounding
    wmin = std::min(wmin, m.w);
    wmax = std::max(wmax, m.w);
  }
  if (wmax == 0.0) {
    wmin = discrete ? nyquist : 1.0;
    wmax = wmin;
  }
  double lo = 1e-3 * std::min(wmin, discrete ? nyquist : wmin);
  double hi = discrete ? nyquist : 1e3 * wmax;
  // Extend while an asymptote with |L| → ∞ (integrators, or toward high frequency a gain that
  // still exceeds 1 and falls) has not crossed 1 yet.
  for (int i = 0; i < 40; ++i) {
    const double a = std::abs(L(lo));
    const double b = std::abs(L(lo / 10.0));
    if (!(std::isfinite(a) && std::isfinite(b)) || a >= 1.0 || b <= 1.5 * a) break;
    lo /= 10.0;
  }
  lo /= 10.0;
  if (!discrete) {
    for (int i = 0; i < 40; ++i) {
      const double a = std::abs(L(hi));
      const double b = std::abs(L(hi * 10.0));
      if (!(std::isfinite(a) && std::isfinite(b)) || a <= 1.0 || b >= a / 1.5) break;
      hi *= 10.0;
    }
    hi *= 10.0;
  }

  std::vector<double> grid;
  const double decades = std::log10(hi / lo);
  const int npts = std::max(2, static_cast<int>(std::ceil(decades * 1000.0)) + 1);
  grid.reserve(static_cast<std::size_t>(npts) + 100 * modes.size());
  for (int i = 0; i < npts; ++i) {
    grid.push_back(lo * std::pow(10.0, decades * static_cast<double>(i) /
                                           static_cast<double>(npts - 1)));
  }
  grid.back() = hi;
  for (const Mode& m : modes) {
    if (m.zeta >= 0.1) continue;
    const double width = std::max(m.zeta, 1e-9);
    for (int t = -40; t <= 40; ++t) {
      const double w = m.w * (1.0 + 0.05 * width * static_cast<double>(t));
      if (w > lo && w < hi) grid.push_back(w);
    }
  }
  std::sort(grid.begin(), grid.end());
  grid.erase(std::unique(grid.begin(), grid.end()), grid.end());

  std::vector<cd> val(grid.size());
  for (std::size_t i = 0; i < grid.size(); ++i) val[i] = L(grid[i]);
  auto finite = [](cd v) { return std::isfinite(v.real()) && std::isfinite(v.imag()); };

  std::vector<double> w180, wc;
  auto im = [&](double w) { return L(w).imag(); };
  auto lg = [&](double w) { return std::log(std::abs(L(w))); };
  for (std::size_t i = 0; i < grid.size(); ++i) {
    const cd a = val[i];
    if (!finite(a)) continue;
    if (a.imag() == 0.0 && a.real() < 0.0) push_unique(w180, grid[i]);
    if (std::abs(a) == 1.0) push_unique(wc, grid[i]);
    if (i + 1 == grid.size() || !finite(val[i + 1])) continue;
    const cd b = val[i + 1];
    if ((a.imag() < 0.0 && b.imag() > 0.0) || (a.imag() > 0.0 && b.imag() < 0.0)) {
      const double w = bisect(grid[i], grid[i + 1], im);
      const cd v = L(w);
      if (finite(v) && v.real() < 0.0 && std::abs(v.imag()) <= 1e-6 * std::abs(v)) {
        push_unique(w180, w);
      }
    }
    const double ma = std::abs(a) - 1.0;
    const double mb = std::abs(b) - 1.0;
    if ((ma < 0.0 && mb > 0.0) || (ma > 0.0 && mb < 0.0)) {
      const double w = bisect(grid[i], grid[i + 1], lg);
      if (finite(L(w))) push_unique(wc, w);
    }
  }

  Margins m;
  m.gain_margin = std::numeric_limits<double>::infinity();
  m.phase_margin_deg = std::numeric_limits<double>::infinity();
  m.phase_crossover_rad_s = std::numeric_limits<double>::quiet_NaN();
  m.gain_crossover_rad_s = std::numeric_limits<double>::quiet_NaN();
  for (double w : w180) {
    const double gm = 1.0 / std::abs(L(w));
    if (gm < m.gain_margin) {
      m.gain_margin = gm;
      m.phase_crossover_rad_s = w;
    }
  }
  for (double w : wc) {
    double pm = 180.0 + std::arg(L(w)) * 180.0 / kPi;  // (0, 360]
    if (pm > 180.0) pm -= 360.0;                       // (−180, 180]
    if (pm < m.phase_margin_deg) {
      m.phase_margin_deg = pm;
      m.gain_crossover_rad_s = w;
    }
  }
  m.gain_margin_dB = std::isinf(m.gain_margin) ? m.gain_margin : 20.0 * std::log10(m.gain_margin);
  return m;
}

Margins margin(const StateSpace& loop) {
  loop.validate();
  if (loop.inputs() != 1 || loop.outputs() != 1) {
    throw DesignError("margin: the loop must be SISO (1 input, 1 output), got " +
                      std::to_string(loop.inputs()) + " inputs and " +
                      std::to_string(loop.outputs()) + " outputs");
  }
  return margin(ss2tf(loop));
}

}  // namespace maglev::control
