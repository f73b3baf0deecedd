// Linear-quadratic regulators and the Riccati and Lyapunov equations behind them.
// Names follow python-control (lqr, dlqr, care, dare, lyap, dlyap).
#pragma once

#include "maglev/control/types.h"

namespace maglev::control {

// Result of an LQR design. Sign convention: u = −K·x.
struct LqrResult {
  Matrix K;                          // m×n gain
  Matrix S;                          // n×n stabilizing solution of the Riccati equation
  ComplexVector closed_loop_poles;   // eig(A − B·K), n entries
};

// Continuous LQR: minimizes ∫ xᵀQx + uᵀRu + 2xᵀNu dt for x' = Ax + Bu.
// Solves AᵀS + SA − (SB + N)R⁻¹(BᵀS + Nᵀ) + Q = 0 and returns K = R⁻¹(BᵀS + Nᵀ).
// Sizes: A n×n, B n×m, Q n×n symmetric positive semi-definite, R m×m symmetric positive
// definite, N n×m (an empty N means zero).
// Throws DesignError for mismatched sizes, non-finite entries, Q or R not symmetric,
// R not positive definite, Q − N R⁻¹ Nᵀ not positive semi-definite, or when no stabilizing
// solution exists ((A, B) not stabilizable, or a mode on the imaginary axis unobservable from Q).
// The returned S satisfies the Riccati equation to rounding level: for well-conditioned problems
// the residual is below 1e-10 relative to ‖Q‖+‖SBR⁻¹BᵀS‖. For a barely stabilizable pair (a huge
// S) no floating-point S can do better than about ε‖S‖²‖BR⁻¹Bᵀ‖, so DesignError ("did not
// converge") is thrown only for a residual far above that (1e-8 relative to
// ‖Q‖ + 2‖A‖‖S‖ + ‖S‖²‖BR⁻¹Bᵀ‖).
LqrResult lqr(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
              const Matrix& N = Matrix());

// Discrete LQR: minimizes Σ x[k]ᵀQx[k] + u[k]ᵀRu[k] + 2x[k]ᵀNu[k] for x[k+1] = Ax[k] + Bu[k].
// Solves S = AᵀSA − (AᵀSB + N)(R + BᵀSB)⁻¹(BᵀSA + Nᵀ) + Q, K = (R + BᵀSB)⁻¹(BᵀSA + Nᵀ).
// closed_loop_poles = eig(A − BK), inside the unit circle. Throws as lqr.
LqrResult dlqr(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
               const Matrix& N = Matrix());

// Continuous algebraic Riccati equation AᵀX + XA − (XB + N)R⁻¹(BᵀX + Nᵀ) + Q = 0;
// returns the stabilizing solution X. Throws as lqr.
Matrix care(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
            const Matrix& N = Matrix());

// Discrete algebraic Riccati equation (see dlqr); returns the stabilizing solution. Throws as lqr.
Matrix dare(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
            const Matrix& N = Matrix());

// Continuous Lyapunov equation A·X + X·Aᵀ + Q = 0 (python-control's lyap convention).
// Throws DesignError when A and −A share an eigenvalue (no unique solution) or sizes mismatch.
Matrix lyap(const Matrix& A, const Matrix& Q);

// Discrete Lyapunov equation A·X·Aᵀ − X + Q = 0.
// Throws DesignError when A has a reciprocal eigenvalue pair (no unique solution).
Matrix dlyap(const Matrix& A, const Matrix& Q);

}  // namespace maglev::control
