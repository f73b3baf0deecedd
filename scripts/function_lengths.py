#!/usr/bin/env python3
"""Lists the functions of the libraries' C++ sources longer than a limit (docs/architecture.md:
"functions a reader can hold in mind"). Exits 1 when there is one, naming each with its file, line
and length. Run by the function_lengths test of the release tree:

    scripts/function_lengths.py [--limit 150] DIR...

A function is a definition whose body starts with a line ending in "{" after a parameter list
(at namespace scope or in a class), measured from that line to its closing brace. Lambdas and
nested blocks count in the function that holds them. Strings, character literals and comments are
skipped when braces are matched."""
import argparse
import os
import re
import sys

SKIP_START = re.compile(r'^\s*(namespace|class|struct|enum|union|extern|if|for|while|switch|do|else|try|catch|return|case|'
                        r'template\s*<[^>]*>\s*(class|struct))\b')
SIGNATURE_END = re.compile(r'\)\s*(const)?\s*(noexcept)?\s*(override|final)?\s*(->\s*[^{]+)?\s*(:\s*[^{]*)?\{\s*$')


def strip(code):
    """The code with strings, character literals and comments blanked (line structure kept)."""
    out, i, n = [], 0, len(code)
    while i < n:
        c = code[i]
        if code.startswith('//', i):
            j = code.find('\n', i)
            j = n if j < 0 else j
            out.append(' ' * (j - i))
            i = j
        elif code.startswith('/*', i):
            j = code.find('*/', i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r'[^\n]', ' ', code[i:j]))
            i = j
        elif code.startswith('R"', i):
            m = re.match(r'R"([^(]*)\(', code[i:])
            if m:
                end = ')' + m.group(1) + '"'
                j = code.find(end, i + m.end())
                j = n if j < 0 else j + len(end)
                out.append(re.sub(r'[^\n]', ' ', code[i:j]))
                i = j
            else:
                out.append(c)
                i += 1
        elif c in '"\'':
            j = i + 1
            while j < n and code[j] != c and code[j] != '\n':
                j += 2 if code[j] == '\\' else 1
            out.append(' ' * (min(j + 1, n) - i))
            i = j + 1
        else:
            out.append(c)
            i += 1
    return ''.join(out)


def functions(path):
    text = strip(open(path, encoding='utf-8').read())
    lines = text.split('\n')
    depth_at = []   # brace depth at the start of each line
    depth = 0
    for line in lines:
        depth_at.append(depth)
        depth += line.count('{') - line.count('}')
    found = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.rstrip().endswith('{') and not SKIP_START.match(line):
            # the signature: this line and the previous ones up to a ; } { or blank
            start = i
            while start > 0 and lines[start - 1].strip() and not re.search(r'[;{}]\s*$', lines[start - 1]) \
                    and not lines[start - 1].strip().startswith('#'):
                start -= 1
            signature = ' '.join(l.strip() for l in lines[start:i + 1])
            if '(' in signature and SIGNATURE_END.search(signature) and not re.search(r'\b(if|for|while|switch|catch)\s*\(', signature) \
                    and not re.search(r'=\s*\[', signature) and not re.search(r'\]\s*\(', signature):
                # find the closing brace
                d = 0
                j = i
                opened = False
                while j < len(lines):
                    for ch in lines[j]:
                        if ch == '{':
                            d += 1
                            opened = True
                        elif ch == '}':
                            d -= 1
                    if opened and d <= 0:
                        break
                    j += 1
                name = re.search(r'([\w:~<>=!+\-*/\[\]]+)\s*\(', signature)
                found.append((name.group(1) if name else signature[:40], start + 1, j - i + 1))
                i = j + 1
                continue
        i += 1
    return found


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--limit', type=int, default=150)
    ap.add_argument('dirs', nargs='+')
    a = ap.parse_args()
    long_ones = []
    for d in a.dirs:
        for root, _, files in os.walk(d):
            for f in sorted(files):
                if f.endswith(('.cpp', '.h', '.c')):
                    p = os.path.join(root, f)
                    for name, line, length in functions(p):
                        if length > a.limit:
                            long_ones.append((p, line, name, length))
    for p, line, name, length in sorted(long_ones):
        print(f'{p}:{line}: {name} is {length} lines (the limit is {a.limit})')
    if long_ones:
        return 1
    print(f'no function over {a.limit} lines in {", ".join(a.dirs)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
