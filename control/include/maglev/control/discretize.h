// Discretization of continuous systems (python-control's c2d).
#pragma once

#include "maglev/control/state_space.h"
#include "maglev/control/transfer_function.h"

namespace maglev::control {

enum class Discretization { zoh, tustin };

// Discretizes a continuous system at sample time Ts (s).
//  zoh:    Ad = e^(A·Ts), Bd = ∫₀^Ts e^(A·τ) dτ · B (from the exponential of [A B; 0 0]·Ts), C, D kept.
//  tustin: s = (2/Ts)(z − 1)/(z + 1): with F = (I − A·Ts/2)⁻¹:
//          Ad = F (I + A·Ts/2), Bd = F B √Ts, Cd = √Ts C F, Dd = D + C F B Ts/2.
// Throws DesignError for Ts not finite or ≤ 0, a system that is already discrete, or (tustin)
// a pole at s = 2/Ts.
StateSpace c2d(const StateSpace& sys, double Ts, Discretization method = Discretization::zoh);

// The same for a SISO transfer function (through tf2ss, c2d and ss2tf).
TransferFunction c2d(const TransferFunction& tf, double Ts,
                     Discretization method = Discretization::zoh);

}  // namespace maglev::control
