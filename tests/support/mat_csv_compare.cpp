// mat_csv_compare FILE.mat FILE.csv: exits 0 when every column of a run's CSV export is in its
// MAT file (GET /api/runs/{id}/trace.mat) as a double column vector equal bit for bit, and
// prints the first difference and exits 1 otherwise (2: a file cannot be read). The browser
// tests (tests/web/downloads.test.mjs) run it on the two files the page downloaded.
#include "mat_csv.h"

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s FILE.mat FILE.csv\n", argv[0]);
    return 2;
  }
  const auto text = mat_csv::read_file(argv[2]);
  if (!text) {
    std::fprintf(stderr, "%s: cannot read it\n", argv[2]);
    return 2;
  }
  std::string error;
  const auto csv = mat_csv::parse_csv(*text, &error);
  if (!csv) {
    std::fprintf(stderr, "%s: %s\n", argv[2], error.c_str());
    return 2;
  }
  const auto result = mat_csv::compare(argv[1], *csv);
  if (result.difference) {
    std::printf("%s differs from %s: %s\n", argv[1], argv[2], result.difference->c_str());
    return 1;
  }
  std::printf("%s: the %zu columns of %s, %zu rows each, are equal bit for bit", argv[1], result.columns, argv[2], result.rows);
  if (result.nan_cells) std::printf(" (%zu NaN cells compared as NaN of the same sign: the CSV's text has no payload)", result.nan_cells);
  std::printf("\n");
  return 0;
}
