// The termios speed constant of a baud rate, shared by the rig link (serial_link.cpp) and the
// emulator's pty (maglev-rig-emulator). Header-only, so that the emulator needs nothing else of
// the rig library.
#pragma once

#include <termios.h>

namespace maglev::rig {

// B9600 ... B3000000 for the rates a USB serial adapter offers; 0 for any other rate.
inline speed_t termios_speed(unsigned baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 500000: return B500000;
    case 576000: return B576000;
    case 921600: return B921600;
    case 1000000: return B1000000;
    case 2000000: return B2000000;
    case 3000000: return B3000000;
    default: return 0;
  }
}

}  // namespace maglev::rig
