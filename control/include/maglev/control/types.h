// Common numeric types and the error type of the controller core.
#pragma once

#include <Eigen/Dense>

#include <stdexcept>
#include <string>

namespace maglev::control {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;
using ComplexVector = Eigen::VectorXcd;
using ComplexMatrix = Eigen::MatrixXcd;

// Thrown by design functions for a problem that has no solution or was posed wrongly
// (sizes that do not match, an uncontrollable pair, R not positive definite, ...).
// The message names the argument and says what was expected.
class DesignError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Thrown when a controller, reference or plant is constructed with a parameter out of range.
// The message names the parameter, the value and the accepted range.
class ParameterError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

}  // namespace maglev::control
