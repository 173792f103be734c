# The table of docs/benchmarks.md (session 10) from the results of gpu-mixed.sh: python3 examples/bench/precisions-table.py RESULTS_DIR
import csv, glob, os, sys
root = sys.argv[1]
rows = []
for f in sorted(glob.glob(os.path.join(root, '*-*/scaling.csv'))):
    for r in csv.DictReader(open(f)):
        rows.append(r)
by = {}
for r in rows:
    by[(r['problem'], r['precision'])] = r
print('| state | particles | precision | ms/step | Cundall | ÷ f64 | forces ms | search ms | contacts/p | wall contacts/p | rebuilds/1000 | status |')
print('|---|---|---|---|---|---|---|---|---|---|---|---|')
for prob in ['FIL', 'DIS', 'AVA']:
    for p in ['f64', 'mixed', 'f32']:
        r = by.get((prob, p))
        if not r: continue
        f64 = by.get((prob, 'f64'))
        def g(k, fmt='%.3f'):
            try: return fmt % float(r[k])
            except: return r.get(k, '')
        ratio = ''
        try: ratio = '%.2f' % (float(r['cundall_particle_steps_per_s']) / float(f64['cundall_particle_steps_per_s']))
        except: pass
        print('| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |' % (prob, r['particles'], p, g('ms_per_step'), g('cundall_particle_steps_per_s', '%.3e'), ratio, g('forces_ms'), g('search_ms'), g('contacts_per_particle', '%.2f'), g('wall_contacts_per_particle', '%.3f'), g('rebuilds_per_1000_steps', '%.0f'), r['status'][:60]))
