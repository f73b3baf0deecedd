// Counts heap allocations made through the global operator new (replaced in alloc_counter.cpp)
// so that tests can prove a real-time path allocates nothing.
#pragma once

#include <atomic>

namespace maglev::test {
long allocations();
}
