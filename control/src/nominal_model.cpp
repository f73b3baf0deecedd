// Nominal plant models of the presets: equations, parameters and analytic Jacobians.
// Equations and parameter values: ../shared/spec/PLANTS.md (checked against the papers).
#include "maglev/control/nominal_model.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>

namespace maglev::control {
namespace {

std::string fmt(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

// A parameter table entry: the documented spec plus the member it reads and writes.
template <typename Params>
struct Field {
  ParameterSpec spec;
  double Params::*member;
};

// Shared get/set by name over a table of fields.
template <typename Params>
class ParameterTable {
 public:
  explicit ParameterTable(std::vector<Field<Params>> fields) : fields_(std::move(fields)) {
    for (const auto& f : fields_) specs_.push_back(f.spec);
  }
  std::span<const ParameterSpec> specs() const { return specs_; }

  const Field<Params>& find(std::string_view preset, std::string_view name) const {
    for (const auto& f : fields_)
      if (f.spec.name == name) return f;
    std::string known;
    for (const auto& f : fields_) known += (known.empty() ? "" : ", ") + f.spec.name;
    throw ParameterError("unknown parameter '" + std::string(name) + "' for preset " +
                         std::string(preset) + " (known: " + known + ")");
  }
  double get(const Params& p, std::string_view preset, std::string_view name) const {
    return p.*(find(preset, name).member);
  }
  void set(Params& p, std::string_view preset, std::string_view name, double value) const {
    const auto& f = find(preset, name);
    if (!std::isfinite(value) || value < f.spec.min || value > f.spec.max)
      throw ParameterError(f.spec.name + " = " + fmt(value) + ": must be a finite number in [" +
                           fmt(f.spec.min) + ", " + fmt(f.spec.max) + "] " + f.spec.unit);
    p.*(f.member) = value;
  }
  // Checks every field against its range (used at construction).
  void validate(const Params& p, std::string_view preset) const {
    Params copy = p;
    for (const auto& f : fields_) set(copy, preset, f.spec.name, p.*(f.member));
  }

 private:
  std::vector<Field<Params>> fields_;
  std::vector<ParameterSpec> specs_;
};

void check_gap(double gap_m, double lo, double hi) {
  if (!std::isfinite(gap_m) || gap_m < lo || gap_m > hi)
    throw ParameterError("gap_m = " + fmt(gap_m) + ": must be within the travel [" + fmt(lo) +
                         ", " + fmt(hi) + "] m");
}

void check_input(double u, double lo, double hi, double gap_m, const std::string& unit) {
  if (u < lo || u > hi)
    throw ParameterError("gap_m = " + fmt(gap_m) + ": the equilibrium input " + fmt(u) + " " +
                         unit + " is outside the actuator range [" + fmt(lo) + ", " + fmt(hi) +
                         "]");
}

StateSpace linear_system(Matrix A, Matrix B, int gap_index) {
  StateSpace s;
  const auto n = A.rows();
  s.A = std::move(A);
  s.B = std::move(B);
  s.C = Matrix::Zero(1, n);
  s.C(0, gap_index) = 1.0;
  s.D = Matrix::Zero(1, 1);
  return s;
}

// ------------------------------------------------------------------------------------------
const ParameterTable<CaucaLowcostParams>& cauca_table() {
  using P = CaucaLowcostParams;
  static const ParameterTable<P> t({
      {{"mass_kg", "kg", 1e-3, 1.0, "mass of the steel ball (Table 1)"}, &P::mass_kg},
      {{"gravity_m_s2", "m/s^2", 1.0, 30.0, "gravitational acceleration"}, &P::gravity_m_s2},
      {{"damping_N_s_m", "N*s/m", 0.0, 1.0, "viscous damping beta (Table 1)"}, &P::damping_N_s_m},
      {{"inductance_L1_H", "H", 1e-3, 10.0, "coil inductance far from the ball, L1 (Table 1)"},
       &P::inductance_L1_H},
      {{"resistance_Ohm", "Ohm", 0.1, 1000.0, "coil resistance R (Table 1)"}, &P::resistance_Ohm},
      {{"force_constant_N_m2_A2", "N*m^2/A^2", 1e-7, 1e-1,
        "force constant c, from the paper's equilibrium (eq. 13: 5 mm, 0.235 A)"},
       &P::force_constant_N_m2_A2},
      {{"amplifier_gain_V", "V", 0.1, 100.0,
        "amplifier gain Ga of G(u) = Ga*max(0, u - u0), fitted to eq. 18"},
       &P::amplifier_gain_V},
      {{"amplifier_dead_zone", "1", 0.0, 0.9, "amplifier dead zone u0 (eq. 18's intercept)"},
       &P::amplifier_dead_zone},
      {{"gap_min_m", "m", 1e-4, 0.05, "travel: the ball against the electromagnet's stop"},
       &P::gap_min_m},
      {{"gap_max_m", "m", 1e-4, 0.05, "travel: the floor the ball rests on"}, &P::gap_max_m},
      {{"operating_gap_m", "m", 1e-4, 0.05, "the paper's operating point (eq. 13)"},
       &P::operating_gap_m},
  });
  return t;
}

class CaucaLowcost final : public NominalModel {
 public:
  explicit CaucaLowcost(const CaucaLowcostParams& p) : p_(p) {
    cauca_table().validate(p_, preset());
    check_travel();
  }
  std::string preset() const override { return "cauca-lowcost"; }
  int states() const override { return 3; }
  std::span<const std::string> state_names() const override {
    static const std::array<std::string, 3> n{"gap_m", "velocity_m_per_s", "coil_current_A"};
    return n;
  }
  int gap_index() const override { return 0; }
  int velocity_index() const override { return 1; }
  int current_index() const override { return 2; }
  std::string input_unit() const override { return "1"; }
  double input_min() const override { return 0.0; }
  double input_max() const override { return 1.0; }
  double gap_min_m() const override { return p_.gap_min_m; }
  double gap_max_m() const override { return p_.gap_max_m; }
  double default_sample_time_s() const override { return 1e-3; }
  double operating_gap_m() const override { return p_.operating_gap_m; }

  double amplifier(double u) const {
    return p_.amplifier_gain_V * std::max(0.0, u - p_.amplifier_dead_zone);
  }

  void rhs(const double* x, double u, double* dx) const override {
    const double y = x[0], v = x[1], i = x[2];
    const double c = p_.force_constant_N_m2_A2, m = p_.mass_kg;
    const double L = p_.inductance_L1_H + 2.0 * c / y;
    dx[0] = v;
    dx[1] = p_.gravity_m_s2 - (p_.damping_N_s_m / m) * v - c * i * i / (m * y * y);
    dx[2] = (amplifier(u) - p_.resistance_Ohm * i - 2.0 * c * v * i / (y * y)) / L;
  }

  Equilibrium equilibrium(double gap_m) const override {
    check_gap(gap_m, p_.gap_min_m, p_.gap_max_m);
    const double i = gap_m * std::sqrt(p_.mass_kg * p_.gravity_m_s2 / p_.force_constant_N_m2_A2);
    const double u = p_.amplifier_dead_zone + p_.resistance_Ohm * i / p_.amplifier_gain_V;
    check_input(u, 0.0, 1.0, gap_m, "(normalized)");
    Equilibrium eq;
    eq.x = Vector(3);
    eq.x << gap_m, 0.0, i;
    eq.u = u;
    return eq;
  }

  bool equilibrium_at(double gap_m, double* x, double& u) const noexcept override {
    if (!(gap_m >= p_.gap_min_m && gap_m <= p_.gap_max_m)) return false;
    const double i = gap_m * std::sqrt(p_.mass_kg * p_.gravity_m_s2 / p_.force_constant_N_m2_A2);
    x[0] = gap_m;
    x[1] = 0.0;
    x[2] = i;
    u = p_.amplifier_dead_zone + p_.resistance_Ohm * i / p_.amplifier_gain_V;
    return true;
  }

  Linearization linearize(const Vector& x, double u) const override {
    const double y = x(0), v = x(1), i = x(2);
    const double c = p_.force_constant_N_m2_A2, m = p_.mass_kg, R = p_.resistance_Ohm;
    const double L = p_.inductance_L1_H + 2.0 * c / y;
    const double Nn = amplifier(u) - R * i - 2.0 * c * v * i / (y * y);
    Matrix A = Matrix::Zero(3, 3);
    A(0, 1) = 1.0;
    A(1, 0) = 2.0 * c * i * i / (m * y * y * y);
    A(1, 1) = -p_.damping_N_s_m / m;
    A(1, 2) = -2.0 * c * i / (m * y * y);
    A(2, 0) = (4.0 * c * v * i / (y * y * y)) / L + Nn * (2.0 * c / (y * y)) / (L * L);
    A(2, 1) = -2.0 * c * i / (y * y * L);
    A(2, 2) = (-R - 2.0 * c * v / (y * y)) / L;
    Matrix B = Matrix::Zero(3, 1);
    B(2, 0) = (u > p_.amplifier_dead_zone ? p_.amplifier_gain_V : 0.0) / L;
    return {linear_system(std::move(A), std::move(B), 0), x, u};
  }

  std::span<const ParameterSpec> parameter_specs() const override { return cauca_table().specs(); }
  double get(std::string_view name) const override { return cauca_table().get(p_, preset(), name); }
  void set(std::string_view name, double value) override {
    CaucaLowcostParams q = p_;
    cauca_table().set(q, preset(), name, value);
    std::swap(p_, q);
    try { check_travel(); } catch (...) { std::swap(p_, q); throw; }
  }
  std::unique_ptr<NominalModel> clone() const override {
    return std::make_unique<CaucaLowcost>(*this);
  }

 private:
  void check_travel() const {
    if (!(p_.gap_min_m < p_.gap_max_m))
      throw ParameterError("gap_min_m = " + fmt(p_.gap_min_m) + ": must be below gap_max_m = " +
                           fmt(p_.gap_max_m));
  }
  CaucaLowcostParams p_;
};

// ------------------------------------------------------------------------------------------
const ParameterTable<Ecp730Params>& ecp_table() {
  using P = Ecp730Params;
  static const ParameterTable<P> t({
      {{"mass_kg", "kg", 1e-3, 10.0, "mass of the magnet (138.31 kg*cm/s^2 / 981 cm/s^2)"},
       &P::mass_kg},
      {{"gravity_m_s2", "m/s^2", 1.0, 30.0, "gravitational acceleration"}, &P::gravity_m_s2},
      {{"a_m", "m", 1e-4, 1.0, "offset a of the force law F = u/(b (y + a)^4) (eq. 2)"}, &P::a_m},
      {{"b_V_N_m4", "V/(N*m^4)", 1.0, 1e9, "constant b of the force law (eq. 2), in SI"},
       &P::b_V_N_m4},
      {{"c1_per_s", "1/s", 0.0, 100.0,
        "viscous friction over mass c1 (nominal 8.563, identified range 5.032 ... 15.29)"},
       &P::c1_per_s},
      {{"input_limit_V", "V", 0.1, 100.0, "the amplifier's limit: u in [-limit, +limit]"},
       &P::input_limit_V},
      {{"gap_min_m", "m", 0.0, 1.0, "travel: the magnet resting on the coil"}, &P::gap_min_m},
      {{"gap_max_m", "m", 1e-3, 1.0, "travel: the top of the glass rod"}, &P::gap_max_m},
      {{"operating_gap_m", "m", 0.0, 1.0, "the paper's setpoint (2 cm)"}, &P::operating_gap_m},
  });
  return t;
}

class Ecp730 final : public NominalModel {
 public:
  explicit Ecp730(const Ecp730Params& p) : p_(p) {
    ecp_table().validate(p_, preset());
    check_travel();
  }
  std::string preset() const override { return "ecp-730"; }
  int states() const override { return 2; }
  std::span<const std::string> state_names() const override {
    static const std::array<std::string, 2> n{"gap_m", "velocity_m_per_s"};
    return n;
  }
  int gap_index() const override { return 0; }
  int velocity_index() const override { return 1; }
  int current_index() const override { return -1; }
  std::string input_unit() const override { return "V"; }
  double input_min() const override { return -p_.input_limit_V; }
  double input_max() const override { return p_.input_limit_V; }
  double gap_min_m() const override { return p_.gap_min_m; }
  double gap_max_m() const override { return p_.gap_max_m; }
  double default_sample_time_s() const override { return 1e-3; }
  double operating_gap_m() const override { return p_.operating_gap_m; }

  double force_gain(double y) const {  // 1/(m b (y + a)^4)
    const double s = y + p_.a_m;
    return 1.0 / (p_.mass_kg * p_.b_V_N_m4 * s * s * s * s);
  }
  void rhs(const double* x, double u, double* dx) const override {
    dx[0] = x[1];
    dx[1] = -p_.c1_per_s * x[1] - p_.gravity_m_s2 + u * force_gain(x[0]);
  }
  Equilibrium equilibrium(double gap_m) const override {
    check_gap(gap_m, p_.gap_min_m, p_.gap_max_m);
    const double u = p_.gravity_m_s2 / force_gain(gap_m);
    check_input(u, -p_.input_limit_V, p_.input_limit_V, gap_m, "V");
    Equilibrium eq;
    eq.x = Vector(2);
    eq.x << gap_m, 0.0;
    eq.u = u;
    return eq;
  }
  bool equilibrium_at(double gap_m, double* x, double& u) const noexcept override {
    if (!(gap_m >= p_.gap_min_m && gap_m <= p_.gap_max_m)) return false;
    x[0] = gap_m;
    x[1] = 0.0;
    u = p_.gravity_m_s2 / force_gain(gap_m);
    return true;
  }
  Linearization linearize(const Vector& x, double u) const override {
    const double s = x(0) + p_.a_m;
    Matrix A = Matrix::Zero(2, 2);
    A(0, 1) = 1.0;
    A(1, 0) = -4.0 * u * force_gain(x(0)) / s;
    A(1, 1) = -p_.c1_per_s;
    Matrix B = Matrix::Zero(2, 1);
    B(1, 0) = force_gain(x(0));
    return {linear_system(std::move(A), std::move(B), 0), x, u};
  }
  std::span<const ParameterSpec> parameter_specs() const override { return ecp_table().specs(); }
  double get(std::string_view name) const override { return ecp_table().get(p_, preset(), name); }
  void set(std::string_view name, double value) override {
    Ecp730Params q = p_;
    ecp_table().set(q, preset(), name, value);
    std::swap(p_, q);
    try { check_travel(); } catch (...) { std::swap(p_, q); throw; }
  }
  std::unique_ptr<NominalModel> clone() const override { return std::make_unique<Ecp730>(*this); }

 private:
  void check_travel() const {
    if (!(p_.gap_min_m < p_.gap_max_m))
      throw ParameterError("gap_min_m = " + fmt(p_.gap_min_m) + ": must be below gap_max_m = " +
                           fmt(p_.gap_max_m));
  }
  Ecp730Params p_;
};

// ------------------------------------------------------------------------------------------
const ParameterTable<QuanserMaglevParams>& quanser_table() {
  using P = QuanserMaglevParams;
  static const ParameterTable<P> t({
      {{"resistance_Ohm", "Ohm", 0.1, 1000.0, "total coil resistance R (Table I)"},
       &P::resistance_Ohm},
      {{"inductance_H", "H", 1e-3, 10.0, "coil inductance Lc (Table I)"}, &P::inductance_H},
      {{"mass_kg", "kg", 1e-3, 10.0, "mass of the ball (Table I)"}, &P::mass_kg},
      {{"Km_N_m2_A2", "N*m^2/A^2", 1e-7, 1e-1, "electromagnetic constant Km (Table I)"},
       &P::Km_N_m2_A2},
      {{"gravity_m_s2", "m/s^2", 1.0, 30.0, "gravitational acceleration (Table I: 9.79)"},
       &P::gravity_m_s2},
      {{"input_max_V", "V", 0.1, 100.0, "amplifier limit: u in [0, input_max_V]"},
       &P::input_max_V},
      {{"gap_min_m", "m", 1e-4, 0.1, "travel: the magnet face (not in the paper)"},
       &P::gap_min_m},
      {{"gap_max_m", "m", 1e-4, 0.1, "travel: the ball's post (not in the paper)"},
       &P::gap_max_m},
      {{"operating_gap_m", "m", 1e-4, 0.1, "the paper's equilibrium Z_eq (Table I)"},
       &P::operating_gap_m},
  });
  return t;
}

class QuanserMaglev final : public NominalModel {
 public:
  explicit QuanserMaglev(const QuanserMaglevParams& p) : p_(p) {
    quanser_table().validate(p_, preset());
    check_travel();
  }
  std::string preset() const override { return "quanser-maglev"; }
  int states() const override { return 3; }
  std::span<const std::string> state_names() const override {
    static const std::array<std::string, 3> n{"coil_current_A", "gap_m", "velocity_m_per_s"};
    return n;
  }
  int gap_index() const override { return 1; }
  int velocity_index() const override { return 2; }
  int current_index() const override { return 0; }
  std::string input_unit() const override { return "V"; }
  double input_min() const override { return 0.0; }
  double input_max() const override { return p_.input_max_V; }
  double gap_min_m() const override { return p_.gap_min_m; }
  double gap_max_m() const override { return p_.gap_max_m; }
  double default_sample_time_s() const override { return 1e-3; }
  double operating_gap_m() const override { return p_.operating_gap_m; }

  void rhs(const double* x, double u, double* dx) const override {
    const double i = x[0], z = x[1];
    dx[0] = (u - p_.resistance_Ohm * i) / p_.inductance_H;
    dx[1] = x[2];
    dx[2] = p_.gravity_m_s2 - (p_.Km_N_m2_A2 / (2.0 * p_.mass_kg)) * (i / z) * (i / z);
  }
  Equilibrium equilibrium(double gap_m) const override {
    check_gap(gap_m, p_.gap_min_m, p_.gap_max_m);
    const double i = gap_m * std::sqrt(2.0 * p_.mass_kg * p_.gravity_m_s2 / p_.Km_N_m2_A2);
    const double u = p_.resistance_Ohm * i;
    check_input(u, 0.0, p_.input_max_V, gap_m, "V");
    Equilibrium eq;
    eq.x = Vector(3);
    eq.x << i, gap_m, 0.0;
    eq.u = u;
    return eq;
  }
  bool equilibrium_at(double gap_m, double* x, double& u) const noexcept override {
    if (!(gap_m >= p_.gap_min_m && gap_m <= p_.gap_max_m)) return false;
    const double i = gap_m * std::sqrt(2.0 * p_.mass_kg * p_.gravity_m_s2 / p_.Km_N_m2_A2);
    x[0] = i;
    x[1] = gap_m;
    x[2] = 0.0;
    u = p_.resistance_Ohm * i;
    return true;
  }
  Linearization linearize(const Vector& x, double u) const override {
    const double i = x(0), z = x(1), k = p_.Km_N_m2_A2 / p_.mass_kg;
    Matrix A = Matrix::Zero(3, 3);
    A(0, 0) = -p_.resistance_Ohm / p_.inductance_H;
    A(1, 2) = 1.0;
    A(2, 0) = -k * i / (z * z);
    A(2, 1) = k * i * i / (z * z * z);
    Matrix B = Matrix::Zero(3, 1);
    B(0, 0) = 1.0 / p_.inductance_H;
    return {linear_system(std::move(A), std::move(B), 1), x, u};
  }
  std::span<const ParameterSpec> parameter_specs() const override {
    return quanser_table().specs();
  }
  double get(std::string_view name) const override {
    return quanser_table().get(p_, preset(), name);
  }
  void set(std::string_view name, double value) override {
    QuanserMaglevParams q = p_;
    quanser_table().set(q, preset(), name, value);
    std::swap(p_, q);
    try { check_travel(); } catch (...) { std::swap(p_, q); throw; }
  }
  std::unique_ptr<NominalModel> clone() const override {
    return std::make_unique<QuanserMaglev>(*this);
  }

 private:
  void check_travel() const {
    if (!(p_.gap_min_m < p_.gap_max_m))
      throw ParameterError("gap_min_m = " + fmt(p_.gap_min_m) + ": must be below gap_max_m = " +
                           fmt(p_.gap_max_m));
  }
  QuanserMaglevParams p_;
};

}  // namespace

std::vector<int> gap_first_order(const NominalModel& model) {
  std::vector<int> order{model.gap_index()};
  for (int k = 0; k < model.states(); ++k)
    if (k != model.gap_index()) order.push_back(k);
  return order;
}

StateSpace to_gap_first(const StateSpace& sys, const std::vector<int>& order) {
  const auto n = static_cast<Eigen::Index>(order.size());
  Matrix T = Matrix::Zero(n, n);  // x_design = T x_model
  for (Eigen::Index k = 0; k < n; ++k) T(k, order[static_cast<size_t>(k)]) = 1.0;
  StateSpace out = sys;
  out.A = T * sys.A * T.transpose();
  out.B = T * sys.B;
  out.C = sys.C * T.transpose();
  return out;
}

std::unique_ptr<NominalModel> make_cauca_lowcost(const CaucaLowcostParams& p) {
  return std::make_unique<CaucaLowcost>(p);
}
std::unique_ptr<NominalModel> make_ecp_730(const Ecp730Params& p) {
  return std::make_unique<Ecp730>(p);
}
std::unique_ptr<NominalModel> make_quanser_maglev(const QuanserMaglevParams& p) {
  return std::make_unique<QuanserMaglev>(p);
}

std::span<const std::string> preset_names() {
  static const std::array<std::string, 3> n{"cauca-lowcost", "ecp-730", "quanser-maglev"};
  return n;
}

std::unique_ptr<NominalModel> make_nominal_model(std::string_view preset) {
  if (preset == "cauca-lowcost") return make_cauca_lowcost();
  if (preset == "ecp-730") return make_ecp_730();
  if (preset == "quanser-maglev") return make_quanser_maglev();
  throw ParameterError("unknown preset '" + std::string(preset) +
                       "' (accepted: cauca-lowcost, ecp-730, quanser-maglev)");
}

}  // namespace maglev::control
