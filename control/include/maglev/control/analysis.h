// Structural analysis of linear systems: controllability, observability, poles and zeros.
#pragma once

#include "maglev/control/state_space.h"
#include "maglev/control/types.h"

namespace maglev::control {

// Controllability matrix [B, AB, ..., A^(n−1)B] (n × n·m). Throws DesignError on size mismatch.
Matrix ctrb(const Matrix& A, const Matrix& B);

// Observability matrix [C; CA; ...; CA^(n−1)] (n·p × n). Throws DesignError on size mismatch.
Matrix obsv(const Matrix& A, const Matrix& C);

// Numerical rank by SVD with tolerance max(rows, cols)·σ_max·eps (as numpy.linalg.matrix_rank).
int matrix_rank(const Matrix& M);

bool is_controllable(const Matrix& A, const Matrix& B);
bool is_observable(const Matrix& A, const Matrix& C);

// Eigenvalues of A, sorted by real part, then imaginary part.
ComplexVector poles(const StateSpace& sys);

// Transmission zeros of a single-input single-output system: the finite generalized
// eigenvalues of the Rosenbrock pencil [A B; C D] − s[I 0; 0 0]. Sorted as poles().
// Empty when there are none, and when G ≡ 0 (the pencil is singular).
// Throws DesignError for a system that is not SISO.
ComplexVector zeros(const StateSpace& sys);

}  // namespace maglev::control
