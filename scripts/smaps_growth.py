#!/usr/bin/env python3
"""Which mappings of a process grew between smaps snapshots.

usage: smaps_growth.py DIR [T0 [T1]]   (DIR holds smaps.<seconds> files, e.g. from the soak
bench with BRAKE_SOAK_SMAPS_DIR; T0, T1 in seconds, the nearest snapshots are taken)

Prints a timeline of the resident memory [kB] by kind of mapping (the main heap, thread
arenas, other anonymous mappings, file-backed ones such as the binary's code, the stack)
with the total and its anonymous part, then every mapping whose Rss changed from T0 to T1,
largest change first. A thread's malloc arena starts 64 MiB-aligned and grows in place, so
it is keyed by its start and stays one row."""
import os, re, sys

def parse(path):
    maps = {}
    cur = None
    for line in open(path):
        m = re.match(r'^([0-9a-f]+)-([0-9a-f]+) (\S+) \S+ \S+ \S+\s*(.*)$', line)
        if m:
            start, end = int(m.group(1), 16), int(m.group(2), 16)
            name = m.group(4).strip()
            # A thread arena starts 64 MiB-aligned and grows in place: key it by its start.
            if not name and start % (64 << 20) == 0 and m.group(3).startswith('rw'):
                cur = (start, 0, '[arena]')
            else:
                cur = (start, end, name)
            maps[cur] = {'perm': m.group(3)}
            continue
        k = line.split(':')[0]
        if cur and k in ('Rss', 'Anonymous', 'Private_Dirty'):
            maps[cur][k] = int(line.split()[1])
    return maps

def kind(key):
    start, end, name = key
    size = end - start
    if name == '[heap]':
        return 'heap'
    if name == '[arena]':
        return 'arena'
    if name.startswith('['):
        return name
    if name:
        return 'file'
    return 'anon'

def main():
    d = sys.argv[1]
    times = sorted(int(f.split('.')[1]) for f in os.listdir(d) if f.startswith('smaps.'))
    t0 = int(sys.argv[2]) if len(sys.argv) > 2 else times[0]
    t1 = int(sys.argv[3]) if len(sys.argv) > 3 else times[-1]
    t0 = min(times, key=lambda t: abs(t - t0)); t1 = min(times, key=lambda t: abs(t - t1))
    print('timeline (Rss kB by kind):')
    kinds = ['heap', 'arena', 'anon', 'file', '[stack]']
    print('t[s]  ' + ' '.join(f'{k:>8}' for k in kinds) + '    total  anonymous')
    for t in times:
        m = parse(f'{d}/smaps.{t}')
        s = {k: 0 for k in kinds}
        for key, v in m.items():
            k = kind(key)
            if k in s:
                s[k] += v.get('Rss', 0)
        total = sum(v.get('Rss', 0) for v in m.values())
        anon = sum(v.get('Anonymous', 0) for v in m.values())
        print(f'{t:5d} ' + ' '.join(f'{s[k]:8d}' for k in kinds) + f' {total:8d} {anon:10d}')
    a, b = parse(f'{d}/smaps.{t0}'), parse(f'{d}/smaps.{t1}')
    rows = []
    for key in set(a) | set(b):
        ra, rb = a.get(key, {}).get('Rss', 0), b.get(key, {}).get('Rss', 0)
        if ra != rb:
            rows.append((rb - ra, key, ra, rb))
    rows.sort(key=lambda r: -abs(r[0]))
    print(f'\nmappings that changed between {t0} s and {t1} s:')
    for dlt, (s, e, n), ra, rb in rows[:40]:
        print(f'{dlt:+7d} kB  {ra:7d} -> {rb:7d}  {s:x}-{e:x} size {max(e-s,0)>>10} kB {kind((s,e,n))} {n}')
    print(f'sum of changes: {sum(r[0] for r in rows):+d} kB')

main()
