#!/bin/bash
# Twenty-fifth session: the frames' device pass (device_points) against a943522, in order of
# what matters most; nothing new starts past $LIMIT seconds of the call.
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
OLD="env PYTHONPATH=$PWD/ab_old_pkg:/tmp/site"
LIMIT=${LIMIT:-400}
T0=$(date +%s)
left() { [ $(( $(date +%s) - T0 )) -lt $LIMIT ]; }
finish() { tar czf $OUT/results.tgz -C $OUT r; exit 0; }
{ nvidia-smi --query-gpu=name --format=csv,noheader; nproc; free -g; } > $R/host.txt 2>&1
cat $R/host.txt
python3 -m usdcloth bench --scene hanging --sizes 1024 --frames 60 --writers 8,1 --json $R/bench_1m_new.json > $R/bench_1m_new.txt 2>&1
tail -3 $R/bench_1m_new.txt; echo "t=$(( $(date +%s) - T0 ))"
(cd ab_old_pkg && python3 -m usdcloth bench --scene hanging --sizes 1024 --frames 60 --writers 8,1 --json $R/bench_1m_old.json > $R/bench_1m_old.txt 2>&1); tail -3 $R/bench_1m_old.txt
echo "t=$(( $(date +%s) - T0 ))"
left || finish
python3 -m usdcloth simulate samples/tablecloth.usda -o /tmp/t1.usdc --no-progress > $R/tablecloth.txt 2>&1
python3 -m usdcloth simulate samples/tablecloth.usda -o /tmp/t4.usdc --writers 4 --no-progress >> $R/tablecloth.txt 2>&1
(cd ab_old_pkg && python3 -m usdcloth simulate ../samples/tablecloth.usda -o /tmp/t_old.usdc --no-progress) >> $R/tablecloth.txt 2>&1
echo "clips (device pass) against one layer (device pass):" >> $R/tablecloth.txt
python3 gpu_cmp24.py /tmp/t4.usdc /tmp/t1.usdc >> $R/tablecloth.txt 2>&1
echo "one layer, device pass against a943522's host pass:" >> $R/tablecloth.txt
python3 gpu_cmp24.py /tmp/t1.usdc /tmp/t_old.usdc >> $R/tablecloth.txt 2>&1
cat $R/tablecloth.txt; echo "t=$(( $(date +%s) - T0 ))"
left || finish
python3 benchmarks/simulate_large.py --frames 48 --writers 8 --folder /tmp --parts > $R/sim8_new.txt 2>&1; tail -15 $R/sim8_new.txt
$OLD python3 benchmarks/simulate_large.py --frames 48 --writers 8 --folder /tmp --parts > $R/sim8_old.txt 2>&1; tail -11 $R/sim8_old.txt
echo "t=$(( $(date +%s) - T0 ))"
left || finish
python3 -m usdcloth bench --scene hanging --sizes 64,256 --frames 60 --writers 1 --json $R/bench_small_new.json > $R/bench_small_new.txt 2>&1
tail -3 $R/bench_small_new.txt
(cd ab_old_pkg && python3 -m usdcloth bench --scene hanging --sizes 64,256 --frames 60 --writers 1 --json $R/bench_small_old.json > $R/bench_small_old.txt 2>&1); tail -3 $R/bench_small_old.txt
echo "t=$(( $(date +%s) - T0 ))"
left || finish
python3 benchmarks/simulate_large.py --frames 48 --folder /tmp --parts > $R/sim1_new.txt 2>&1; tail -15 $R/sim1_new.txt
$OLD python3 benchmarks/simulate_large.py --frames 48 --folder /tmp --parts > $R/sim1_old.txt 2>&1; tail -11 $R/sim1_old.txt
finish
