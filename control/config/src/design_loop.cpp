// linear_loop(): each law's linear model around its operating point (design_views.h).
//
// Output-feedback laws (PD, PID, transfer function, state space, feedback linearization's
// outer loops) are written as u = (nR·r − nY·y)/dC over one denominator, in continuous time as
// polynomials in s and in discrete time as the law runs (the PID's sums and differences, the
// student's system as discretized). State-feedback laws (state feedback, LQR + integral) are
// written on the gap-first state. The discrete loop is the zero-order-hold plant closed by the
// discrete law measuring z = Cm·x:
//   xc[k+1] = Ac xc + Br r + Bz z,   v = Cc xc + Dr r + Dz z.
#include "maglev/config/design_views.h"

#include "maglev/config/experiment.h"
#include "maglev/control/analysis.h"
#include "maglev/control/discretize.h"
#include "maglev/control/feedback_linearization.h"
#include "maglev/control/linear_controller.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/nominal_model.h"
#include "maglev/control/pid_controller.h"
#include "maglev/control/state_feedback.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace maglev::config {
namespace {

namespace ctl = maglev::control;
using ctl::Matrix;
using ctl::StateSpace;
using ctl::TransferFunction;
using ctl::Vector;

Vector poly(std::initializer_list<double> c) {
  Vector v(static_cast<Eigen::Index>(c.size()));
  Eigen::Index i = 0;
  for (double x : c) v(i++) = x;
  return v;
}

Vector conv(const Vector& a, const Vector& b) {
  Vector c = Vector::Zero(a.size() + b.size() - 1);
  for (Eigen::Index i = 0; i < a.size(); ++i)
    for (Eigen::Index j = 0; j < b.size(); ++j) c(i + j) += a(i) * b(j);
  return c;
}

Vector padd(const Vector& a, const Vector& b) {
  const Eigen::Index n = std::max(a.size(), b.size());
  Vector c = Vector::Zero(n);
  c.tail(a.size()) += a;
  c.tail(b.size()) += b;
  return c;
}

// Drops leading coefficients that are exactly zero (those the relative degree makes zero).
Vector trim(const Vector& p) {
  Eigen::Index lead = 0;
  while (lead + 1 < p.size() && p(lead) == 0.0) ++lead;
  return p.tail(p.size() - lead);
}

}  // namespace

// The plant's transfer function with its relative degree exact: the numerator's leading
// coefficients, which are zero in exact arithmetic when C·A^k·B = 0, are set to zero.
TransferFunction exact_tf(const StateSpace& p) {
  TransferFunction tf = ctl::ss2tf(p);
  if (p.D(0, 0) != 0.0) return tf;   // the Markov parameters alone do not give the coefficients then
  tf.num(0) = 0.0;   // exactly D: the coefficient of s^n
  Matrix AkB = p.B;
  const double scale = p.C.norm() * p.B.norm();
  double anorm = 1.0;
  for (Eigen::Index k = 0; k + 1 < tf.num.size(); ++k) {
    const double markov = (p.C * AkB)(0, 0);
    if (std::abs(markov) > 1e-12 * scale * anorm) break;
    tf.num(k + 1) = 0.0;   // the coefficient of s^(n−k−1)
    AkB = p.A * AkB;
    anorm *= std::max(1.0, p.A.norm());
  }
  return tf;
}

namespace {

TransferFunction plant_tf(const StateSpace& p) { return exact_tf(p); }

StateSpace siso(const Matrix& A, const Matrix& B, const Matrix& C, double dt = 0.0) {
  return {A, B, C, Matrix::Zero(C.rows(), B.cols()), dt};
}

// The discrete law on z.
struct DiscreteLaw {
  Matrix Ac, Br, Bz, Cc, Dr, Dz;
};

DiscreteLaw static_law(double Dr, const Matrix& Dz) {
  const auto mz = Dz.cols();
  return {Matrix::Zero(0, 0), Matrix::Zero(0, 1), Matrix::Zero(0, mz), Matrix::Zero(1, 0), Matrix::Constant(1, 1, Dr), Dz};
}

// u = (nR r − nY y)/dC (proper, discrete) on z = y, in observable form: both numerators share
// the denominator's states.
DiscreteLaw output_law(const Vector& nR, const Vector& nY, const Vector& dC, double dt) {
  const StateSpace r = ctl::tf2ss({nR, dC, dt});
  const StateSpace y = ctl::tf2ss({nY, dC, dt});
  return {r.A.transpose(), r.C.transpose(), -y.C.transpose(), r.B.transpose(), r.D, -y.D};
}

// Bk, Dk: a constant input of the law (nc×1, 1×1; empty: none): a student's two-input system fed
// the absolute gap and reference sees s·g0 on both.
void close_loop(LinearLoop& out, const StateSpace& plant_d, const Matrix& Cm, const DiscreteLaw& k, const Matrix& Bk_in = {},
                const Matrix& Dk_in = {}) {
  const auto n = plant_d.A.rows(), nc = k.Ac.rows();
  const Matrix& Ap = plant_d.A;
  const Matrix& Bp = plant_d.B;
  const Matrix& Cy = plant_d.C;
  const double dt = plant_d.dt;
  Matrix A(n + nc, n + nc), B(n + nc, 3), C(2, n + nc), D = Matrix::Zero(2, 3);
  const Matrix Bk = Bk_in.size() ? Bk_in : Matrix::Zero(nc, 1), Dk = Dk_in.size() ? Dk_in : Matrix::Zero(1, 1);
  A.topLeftCorner(n, n) = Ap + Bp * k.Dz * Cm;
  A.topRightCorner(n, nc) = Bp * k.Cc;
  A.bottomLeftCorner(nc, n) = k.Bz * Cm;
  A.bottomRightCorner(nc, nc) = k.Ac;
  B.topRows(n) << Bp * k.Dr, Bp, Bp * Dk;
  B.bottomRows(nc) << k.Br, Matrix::Zero(nc, 1), Bk;
  C.topRows(1) << Cy, Matrix::Zero(1, nc);
  C.bottomRows(1) << k.Dz * Cm, k.Cc;
  D(1, 0) = k.Dr(0, 0);
  D(1, 2) = Dk(0, 0);
  out.closed_d = {A, B, C, D, dt};
  Matrix Al = Matrix::Zero(n + nc, n + nc), Bl = Matrix::Zero(n + nc, 1), Cl(1, n + nc);
  Al.topLeftCorner(n, n) = Ap;
  Al.bottomLeftCorner(nc, n) = k.Bz * Cm;
  Al.bottomRightCorner(nc, nc) = k.Ac;
  Bl.topRows(n) = Bp;
  Cl << -k.Dz * Cm, -k.Cc;
  out.loop_d = siso(Al, Bl, Cl, dt);
}

// Continuous L and T of u = (nR r − nY y)/dC on the plant nP/dP.
void output_continuous(LinearLoop& out, const TransferFunction& P, const Vector& nR, const Vector& nY, const Vector& dC) {
  const Vector den = conv(trim(dC), P.den);   // a PD without a filter has dC = 0·s + 1
  const Vector lnum = trim(conv(nY, P.num));
  out.loop_c = TransferFunction{lnum, den, 0.0};
  out.closed_c = TransferFunction{trim(conv(nR, P.num)), padd(den, lnum), 0.0};
}

Vector vector_of(const nlohmann::json& a) {
  Vector v(static_cast<Eigen::Index>(a.size()));
  for (size_t i = 0; i < a.size(); ++i) v(static_cast<Eigen::Index>(i)) = a[i].get<double>();
  return v;
}

Matrix matrix_of(const nlohmann::json& a) {
  const size_t rows = a.size(), cols = rows ? a[0].size() : 0;
  Matrix m(static_cast<Eigen::Index>(rows), static_cast<Eigen::Index>(cols));
  for (size_t i = 0; i < rows; ++i)
    for (size_t j = 0; j < cols; ++j) m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = a[i][j].get<double>();
  return m;
}

double param(const nlohmann::json& c, const char* name, double fallback = 0.0) {
  const auto& p = c.at("parameters");
  return p.contains(name) && p[name].is_number() ? p[name].get<double>() : fallback;
}

double error_scale(const nlohmann::json& c) {
  const auto& p = c.at("parameters");
  const std::string u = p.contains("error_unit") && p["error_unit"].is_string() ? p["error_unit"].get<std::string>() : "m";
  return u == "cm" ? 100.0 : u == "mm" ? 1000.0 : 1.0;
}

struct Plant {
  ctl::Linearization lin;   // model order
  StateSpace d;             // zero-order hold
  TransferFunction tf;
};

Plant plant_at(const ctl::NominalModel& model, double gap_m, double Ts) {
  const ctl::Equilibrium eq = model.equilibrium(gap_m);
  Plant p{model.linearize(eq.x, eq.u), {}, {}};
  p.lin.u0 = eq.u;
  p.d = ctl::c2d(p.lin.sys, Ts, ctl::Discretization::zoh);
  p.tf = plant_tf(p.lin.sys);
  return p;
}

// Where a law with a static gain dc from the error to the input (+infinity with an integrator)
// and an offset settles for the reference r0: the gap g where offset + dc·(r0 − g) = u_eq(g),
// the root nearest r0 (r0 itself when there is none, or with an integrator).
double settled_gap(const ctl::NominalModel& model, double r0, double offset, double dc) {
  if (!std::isfinite(dc)) return r0;
  std::vector<double> x(static_cast<size_t>(model.states()));
  const auto f = [&](double g, double& out) {
    double u = 0.0;
    if (!model.equilibrium_at(g, x.data(), u)) return false;
    out = offset + dc * (r0 - g) - u;
    return std::isfinite(out);
  };
  const double lo = model.gap_min_m(), hi = model.gap_max_m();
  const int n = 400;
  double best = r0, best_dist = INFINITY, ga = lo, fa = 0.0;
  bool have_a = f(ga, fa);
  for (int i = 1; i <= n; ++i) {
    double gb = lo + (hi - lo) * i / n, fb = 0.0;
    const bool have_b = f(gb, fb);
    if (have_a && have_b && (fa <= 0.0) != (fb <= 0.0)) {
      double a = ga, b = gb, va = fa;
      for (int it = 0; it < 100 && b - a > 1e-15; ++it) {
        const double m = 0.5 * (a + b);
        double vm = 0.0;
        if (!f(m, vm)) break;
        if ((vm <= 0.0) == (va <= 0.0)) {
          a = m;
          va = vm;
        } else {
          b = m;
        }
      }
      const double root = 0.5 * (a + b);
      if (std::abs(root - r0) < best_dist) {
        best_dist = std::abs(root - r0);
        best = root;
      }
    }
    ga = gb;
    fa = fb;
    have_a = have_b;
  }
  return best;
}

void pid_loop(LinearLoop& out, const ctl::PidController& pid, const ctl::NominalModel& model, double Ts, double r0, bool pinned) {
  const ctl::PidParams& k = pid.params();
  if (!pinned) out.operating_gap_m = settled_gap(model, r0, k.offset, std::isfinite(k.Ti_s) ? INFINITY : k.Kp * k.error_scale);
  const Plant p = plant_at(model, out.operating_gap_m, Ts);
  out.u_eq = p.lin.u0;
  out.bias = k.offset - p.lin.u0;
  const double g = k.Kp * k.error_scale, Tf = k.derivative_filter_s, Td = k.Td_s;
  const bool integral = std::isfinite(k.Ti_s);
  const bool d_on_error = k.derivative_on == ctl::DerivativeOn::error;
  // continuous: Kp·s·[1 + 1/(Ti s) + Td s/(Tf s + 1)]
  const Vector filt = poly({Tf, 1.0});
  Vector dC = integral ? conv(poly({k.Ti_s, 0.0}), filt) : filt;
  Vector P = dC, I = poly({0.0}), D = integral ? poly({Td * k.Ti_s, 0.0, 0.0}) : poly({Td, 0.0});
  if (integral) I = filt;
  Vector nY = g * padd(padd(P, I), D), nR = g * (d_on_error ? padd(padd(P, I), D) : padd(P, I));
  output_continuous(out, p.tf, nR, nY, dC);
  // discrete: I[k+1] = I + (Ts/Ti) e, D(z) = (z − 1)/((Tf + Ts) z − Tf)
  const Vector dfilt = poly({Tf + Ts, -Tf});
  dC = integral ? conv(poly({1.0, -1.0}), dfilt) : dfilt;
  P = dC;
  I = integral ? Vector((Ts / k.Ti_s) * dfilt) : poly({0.0});
  D = integral ? Vector(Td * conv(poly({1.0, -1.0}), poly({1.0, -1.0}))) : Vector(Td * poly({1.0, -1.0}));
  nY = g * padd(padd(P, I), D);
  nR = g * (d_on_error ? padd(padd(P, I), D) : padd(P, I));
  close_loop(out, p.d, p.lin.sys.C, output_law(nR, nY, dC, Ts));
  out.model = "the nominal plant linearized at the operating gap with the PID's sums and differences at the sample time";
}

// The static gain of a discrete system from input `input` (+infinity with a pole at z = 1).
double dc_gain(const StateSpace& d, int input) {
  const auto n = d.A.rows();
  if (n == 0) return d.D(0, input);
  const Matrix M = Matrix::Identity(n, n) - d.A;
  const Eigen::FullPivLU<Matrix> lu(M);
  if (!lu.isInvertible()) return INFINITY;
  return (d.C * lu.solve(d.B.col(input)))(0, 0) + d.D(0, input);
}

void linear_law_loop(LinearLoop& out, const ctl::LinearController& lc, const nlohmann::json& c,
                     const ctl::NominalModel& model, double Ts, double r0, bool pinned) {
  const auto& ps = c.at("parameters");
  const double s = error_scale(c);
  if (!pinned) {
    const StateSpace& d = lc.discrete_system();
    // u = offset + C_r r + C_y y at rest: on the error, C_r = -C_y = s·dc
    // u = offset + s·(dc_r·r + dc_1·y) at rest; on the error dc_1 = −dc_r
    const bool two_inputs = d.B.cols() == 2;
    const double dc_r = s * dc_gain(d, 0), dc_1 = two_inputs ? s * dc_gain(d, 1) : -dc_r;
    out.operating_gap_m = !std::isfinite(dc_r) || !std::isfinite(dc_1) ? r0 : settled_gap(model, r0, param(c, "offset") + (dc_r + dc_1) * r0, -dc_1);
  }
  const Plant p = plant_at(model, out.operating_gap_m, Ts);
  out.u_eq = p.lin.u0;
  out.bias = param(c, "offset") - p.lin.u0;
  const bool two = ps.value("input", std::string("error")) == "reference-and-measurement";
  const StateSpace& d = lc.discrete_system();
  DiscreteLaw law{d.A, s * d.B.col(0), -s * d.B.col(0), d.C, s * d.D.col(0), -s * d.D.col(0)};
  Matrix Bk, Dk;
  if (two) {   // w = s·(r, y) of the absolute signals: s·g0 on both inputs beside the deviations
    law.Bz = s * d.B.col(1);
    law.Dz = s * d.D.col(1);
    Bk = s * out.operating_gap_m * (d.B.col(0) + d.B.col(1));
    Dk = s * out.operating_gap_m * (d.D.col(0) + d.D.col(1));
  }
  close_loop(out, p.d, p.lin.sys.C, law, Bk, Dk);
  out.model = "the nominal plant linearized at the operating gap with the controller as discretized";
  if (ps.value("domain", std::string("continuous")) != "continuous") {
    out.no_continuous = "the controller is given in discrete time";
    return;
  }
  Vector nR, nY, dC;
  if (c.at("type") == "transfer-function") {
    dC = vector_of(ps.at("den"));
    nR = nY = s * vector_of(ps.at("num"));
  } else {
    const auto rows = [&](const char* k) { return matrix_of(ps.at(k)); };
    StateSpace sys{rows("A"), rows("B"), rows("C"), Matrix::Zero(1, two ? 2 : 1), 0.0};
    if (ps.contains("D") && !ps["D"].is_null()) sys.D = rows("D");
    const TransferFunction ch0 = ctl::ss2tf(sys, 0, 0);
    dC = ch0.den;
    nR = s * ch0.num;
    nY = two ? Vector(-s * ctl::ss2tf(sys, 1, 0).num) : nR;
  }
  output_continuous(out, p.tf, trim(nR), trim(nY), dC);
}

// (N_x, N_u): how the law's reference state and input move with r, gap-first.
std::pair<Vector, double> reference_gains(const ctl::NominalModel& model, const std::vector<int>& order, double g0,
                                          bool equilibrium_form) {
  const auto n = static_cast<Eigen::Index>(order.size());
  Vector Nx = Vector::Zero(n);
  if (!equilibrium_form) {
    Nx(0) = 1.0;
    return {Nx, 0.0};
  }
  const double h = 1e-7;
  const ctl::Equilibrium a = model.equilibrium(g0 - h), b = model.equilibrium(g0 + h);
  for (Eigen::Index k = 0; k < n; ++k) Nx(k) = (b.x(order[static_cast<size_t>(k)]) - a.x(order[static_cast<size_t>(k)])) / (2 * h);
  return {Nx, (b.u - a.u) / (2 * h)};
}

void state_feedback_loop(LinearLoop& out, const ctl::StateFeedbackController& sf, const nlohmann::json& c,
                         const ctl::NominalModel& model, double Ts) {
  const auto& d = sf.design();
  const std::vector<int> order = ctl::gap_first_order(model);
  const ctl::Equilibrium eq = model.equilibrium(d.operating_gap_m);
  const StateSpace lin = ctl::to_gap_first(model.linearize(eq.x, eq.u).sys, order);
  const bool eq_form = c.at("parameters").value("reference_form", std::string("equilibrium")) == "equilibrium";
  const auto [Nx, Nu] = reference_gains(model, order, d.operating_gap_m, eq_form);
  const double N = Nu + (d.K * Nx)(0, 0);
  out.operating_gap_m = d.operating_gap_m;
  out.u_eq = d.u_eq;
  out.loop_c = plant_tf(siso(lin.A, lin.B, d.K));
  out.closed_c = plant_tf(siso(lin.A - lin.B * d.K, lin.B * N, lin.C));
  // As it runs: every state but the velocity measured, the velocity from the gap through the
  // filter v[k] = a v[k−1] + b (y[k] − y[k−1]) (state_feedback.cpp), on controller states
  // (v[k−1], y[k−1]).
  const auto n = lin.A.rows();
  const double tau = param(c, "velocity_filter_tau_s", 0.004), cT = 2.0 / Ts;
  const double a = tau > 0.0 ? -(1.0 - tau * cT) / (tau * cT + 1.0) : 0.0, b = tau > 0.0 ? cT / (tau * cT + 1.0) : 1.0 / Ts;
  Eigen::Index vel = 0;
  while (order[static_cast<size_t>(vel)] != model.velocity_index()) ++vel;
  Matrix Cm = Matrix::Identity(n, n), Dz = -d.K;
  const double kv = d.K(0, vel);
  Dz(0, 0) -= kv * b;
  Dz(0, vel) = 0.0;
  Cm.row(vel).setZero();   // the velocity is not measured
  Matrix Bz = Matrix::Zero(2, n);
  Bz(0, 0) = b;
  Bz(1, 0) = 1.0;
  const DiscreteLaw law{Matrix{{a, -b}, {0.0, 0.0}}, Matrix::Zero(2, 1), Bz, Matrix{{-kv * a, kv * b}}, Matrix::Constant(1, 1, N), Dz};
  close_loop(out, ctl::c2d(lin, Ts, ctl::Discretization::zoh), Cm, law);
  out.model = "continuous: the design (the gain on the whole linearized state); discrete: as it runs, the velocity from the gap through its filter";
}

void integral_loop(LinearLoop& out, const ctl::LqrIntegralObserverController& lq, const ctl::NominalModel& model, double Ts) {
  const auto& d = lq.design();
  const std::vector<int> order = ctl::gap_first_order(model);
  const ctl::Equilibrium eq = model.equilibrium(d.operating_gap_m);
  const StateSpace lin = ctl::to_gap_first(model.linearize(eq.x, eq.u).sys, order);
  const auto n = lin.A.rows();
  Matrix Aa = Matrix::Zero(n + 1, n + 1), Ba = Matrix::Zero(n + 1, 1), Ca = Matrix::Zero(1, n + 1), Ea = Matrix::Zero(n + 1, 1);
  Aa.topLeftCorner(n, n) = lin.A;
  Aa.bottomLeftCorner(1, n) = -lin.C;
  Ba.topRows(n) = lin.B;
  Ca.leftCols(n) = lin.C;
  Ea(n, 0) = 1.0;
  out.operating_gap_m = d.operating_gap_m;
  out.u_eq = d.u_eq;
  out.loop_c = plant_tf(siso(Aa, Ba, d.K));
  out.closed_c = plant_tf(siso(Aa - Ba * d.K, Ea, Ca));
  out.observer_poles = d.observer_poles;
  DiscreteLaw law{Matrix::Constant(1, 1, 1.0), Matrix::Constant(1, 1, Ts), -Ts * lin.C, Matrix::Constant(1, 1, -d.K(0, n)),
                  Matrix::Zero(1, 1), -d.K.leftCols(n)};
  close_loop(out, ctl::c2d(lin, Ts, ctl::Discretization::zoh), Matrix::Identity(n, n), law);
  out.model = "the design model: the linearization at the operating gap with the integral, the observer's estimate taken as exact (its poles are apart)";
}

void fl_loop(LinearLoop& out, const ctl::FeedbackLinearizationController& fl, double Ts) {
  const auto& k = fl.params();
  const bool pi = fl.mode() != ctl::FlMode::fl;
  Matrix A{{0.0, 1.0}, {0.0, 0.0}}, B{{0.0}, {1.0}}, C{{1.0, 0.0}};
  const StateSpace dbl = siso(A, B, C);
  const TransferFunction P{poly({1.0}), poly({1.0, 0.0, 0.0}), 0.0};
  const double k1 = k.k1, k2 = k.k2;
  if (pi) {
    output_continuous(out, P, poly({k1 * k.kp, k1 * k.ki}), poly({k2, k1 * (1.0 + k.kp), k1 * k.ki}), poly({1.0, 0.0}));
    DiscreteLaw law{Matrix::Constant(1, 1, 1.0), Matrix::Constant(1, 1, Ts), Matrix{{-Ts, 0.0}}, Matrix::Constant(1, 1, k1 * k.ki),
                    Matrix::Constant(1, 1, k1 * k.kp), Matrix{{-k1 * (1.0 + k.kp), -k2}}};
    close_loop(out, ctl::c2d(dbl, Ts, ctl::Discretization::zoh), Matrix::Identity(2, 2), law);
  } else {
    output_continuous(out, P, poly({k1}), poly({k2, k1}), poly({1.0}));
    close_loop(out, ctl::c2d(dbl, Ts, ctl::Discretization::zoh), Matrix::Identity(2, 2), static_law(k1, Matrix{{-k1, -k2}}));
  }
  out.observer_poles = ctl::roots(poly({1.0, k.h1 + k.c1_per_s, k.h1 * k.c1_per_s + k.h2}));
  out.input_unit = "";
  out.model = std::string("the feedback-linearized loop: the gap as a double integrator of v, the observer's estimate taken as exact (its poles are apart)") +
              (fl.mode() == ctl::FlMode::fl_switched ? "; the switched law in its PI mode, outside the switching region" : "");
}

// The operating point of a law that has none of its own: the first reference, within the
// travel and held by some input; else the model's.
double operating_gap(const ctl::NominalModel& model, double r0) {
  const double g = std::clamp(r0, model.gap_min_m(), model.gap_max_m());
  try {
    (void)model.equilibrium(g);
    return g;
  } catch (const ctl::ParameterError&) {
    return model.operating_gap_m();
  }
}

}  // namespace

LinearLoop linear_loop(const ctl::Controller& law, const nlohmann::json& controller, const ctl::NominalModel& model,
                       double Ts, double r0, double pinned_gap_m) {
  LinearLoop out;
  out.law = controller.at("type").get<std::string>();
  out.input_unit = model.input_unit();
  const bool pinned = std::isfinite(pinned_gap_m);
  out.operating_gap_m = pinned ? pinned_gap_m : std::isfinite(r0) ? operating_gap(model, r0) : model.operating_gap_m();
  if (const auto* pid = dynamic_cast<const ctl::PidController*>(&law)) pid_loop(out, *pid, model, Ts, out.operating_gap_m, pinned);
  else if (const auto* lc = dynamic_cast<const ctl::LinearController*>(&law)) linear_law_loop(out, *lc, controller, model, Ts, out.operating_gap_m, pinned);
  else if (const auto* sf = dynamic_cast<const ctl::StateFeedbackController*>(&law)) state_feedback_loop(out, *sf, controller, model, Ts);
  else if (const auto* lq = dynamic_cast<const ctl::LqrIntegralObserverController*>(&law)) integral_loop(out, *lq, model, Ts);
  else if (const auto* fl = dynamic_cast<const ctl::FeedbackLinearizationController*>(&law)) fl_loop(out, *fl, Ts);
  else throw ctl::DesignError(out.law + " has no linear design to view");
  return out;
}

}  // namespace maglev::config
