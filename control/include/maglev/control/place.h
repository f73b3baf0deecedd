// Pole placement and observer gains.
#pragma once

#include "maglev/control/state_space.h"
#include "maglev/control/types.h"

namespace maglev::control {

// Result of a pole-placement design. Sign convention: u = −K·x.
struct PlaceResult {
  Matrix K;                          // m×n
  ComplexVector closed_loop_poles;   // eig(A − B·K), as computed from the result
};

// Places the eigenvalues of A − B·K at `poles` (n entries; complex poles must come in
// conjugate pairs, matched within 1e-9 relative). Single-input systems use Ackermann's formula
// on the controllable pair; multi-input systems are reduced to single input by a fixed,
// deterministic feedback that makes one input column control the whole state (Heymann). Each
// input column is tried in order as that column (with two fixed chain policies) and the gain
// whose eig(A − B·K) is closest to `poles` is returned, so the result is deterministic; the gain
// is valid but not the minimum-norm one.
// Throws DesignError for mismatched sizes, a wrong number of poles, poles not in conjugate
// pairs, non-finite values, or an uncontrollable (A, B) (rank of ctrb below n).
PlaceResult place(const Matrix& A, const Matrix& B, const ComplexVector& poles);

// Full-order (Luenberger) observer x̂' = A x̂ + B u + L (y − C x̂ − D u).
struct ObserverResult {
  Matrix L;                       // n×p
  ComplexVector observer_poles;   // eig(A − L·C)
};

// Places eig(A − L·C) at `poles` (by duality with place). Throws DesignError as place, with
// "unobservable (A, C)" for a pair that cannot be observed.
ObserverResult observer_gain(const Matrix& A, const Matrix& C, const ComplexVector& poles);

// Reduced-order (Luenberger/Gopinath) observer for a system whose first p states are measured
// directly, y = x_m (reorder the states first if they are not). With the partition
//   x = (x_m, x_u),  x_m' = A11 x_m + A12 x_u + B1 u,  x_u' = A21 x_m + A22 x_u + B2 u,
// the observer is
//   z' = M z + N u + P y,   x̂_u = z + L y,
//   M = A22 − L A12,  N = B2 − L B1,  P = A21 + M L − L A11         (seed 002, eq. 23–25),
// and the estimation error obeys e' = M e. The gain L ((n−p)×p) places eig(M) at `poles`
// ((n − p) entries).
struct ReducedObserverResult {
  Matrix L;                       // (n−p)×p
  Matrix M;                       // (n−p)×(n−p)
  Matrix N;                       // (n−p)×m
  Matrix P;                       // (n−p)×p
  ComplexVector observer_poles;   // eig(M)
};

// `measured` is p, the number of leading states that are measured. Throws DesignError for
// mismatched sizes, p not in [1, n−1], a wrong number of poles, or (A22, A12) unobservable.
ReducedObserverResult reduced_order_observer(const Matrix& A, const Matrix& B, int measured,
                                             const ComplexVector& poles);

}  // namespace maglev::control
