"""The multi-source Dijkstra of ``usdcloth.model.nearest_pins`` as one sequential Warp
kernel on the CPU: the same algorithm, compiled, for meshes of millions of edges (the
Python loop took 11 s of the 1M-point grid's model build). Its binary heap orders
entries by (distance, point) as Python's heapq orders its tuples, so the points leave
it in the same order and every distance, anchor and parent comes out the same.
"""

import warp as wp


@wp.func
def heap_less(distance_a: wp.float64, point_a: int, distance_b: wp.float64, point_b: int):
    """(d_a, p_a) < (d_b, p_b), lexicographically."""
    return distance_a < distance_b or (distance_a == distance_b and point_a < point_b)


@wp.func
def heap_push(heap_distance: wp.array(dtype=wp.float64), heap_point: wp.array(dtype=wp.int32), size: int,
              entry_distance: wp.float64, entry_point: int):
    """Adds (entry_distance, entry_point) to the heap of ``size`` entries (sifted up from
    the end); returns the new size."""
    place = size
    while place > 0:
        up = (place - 1) // 2
        if heap_less(entry_distance, entry_point, heap_distance[up], heap_point[up]):
            heap_distance[place] = heap_distance[up]
            heap_point[place] = heap_point[up]
            place = up
        else:
            break
    heap_distance[place] = entry_distance
    heap_point[place] = entry_point
    return size + 1


@wp.kernel
def multi_source_dijkstra(
    start: wp.array(dtype=wp.int32),
    target: wp.array(dtype=wp.int32),
    weight: wp.array(dtype=wp.float64),
    pins: wp.array(dtype=wp.int32),
    heap_distance: wp.array(dtype=wp.float64),
    heap_point: wp.array(dtype=wp.int32),
    distance: wp.array(dtype=wp.float64),
    anchor: wp.array(dtype=wp.int32),
    parent: wp.array(dtype=wp.int32),
):
    """Launched with dim 1. Point v's neighbours are target[start[v]:start[v + 1]] at
    weight [m]; ``distance`` comes in as +inf, ``anchor`` and ``parent`` as -1. The heap
    arrays hold at least len(pins) + len(target) entries (one a pin, one a relaxation)."""
    size = int(0)
    for p in range(pins.shape[0]):
        pin = pins[p]
        distance[pin] = wp.float64(0.0)
        anchor[pin] = pin
        parent[pin] = pin
        size = heap_push(heap_distance, heap_point, size, wp.float64(0.0), pin)
    while size > 0:
        d = heap_distance[0]
        v = heap_point[0]
        # Pop: the last entry sifts down from the root.
        size = size - 1
        last_distance = heap_distance[size]
        last_point = heap_point[size]
        place = int(0)
        while True:
            child = 2 * place + 1
            if child >= size:
                break
            if child + 1 < size and heap_less(heap_distance[child + 1], heap_point[child + 1],
                                              heap_distance[child], heap_point[child]):
                child = child + 1
            if heap_less(heap_distance[child], heap_point[child], last_distance, last_point):
                heap_distance[place] = heap_distance[child]
                heap_point[place] = heap_point[child]
                place = child
            else:
                break
        if size > 0:
            heap_distance[place] = last_distance
            heap_point[place] = last_point
        if d > distance[v]:
            continue  # a stale entry: v was reached shorter since
        for k in range(start[v], start[v + 1]):
            u = target[k]
            candidate = d + weight[k]
            if candidate < distance[u]:
                distance[u] = candidate
                anchor[u] = anchor[v]
                parent[u] = v
                size = heap_push(heap_distance, heap_point, size, candidate, u)
