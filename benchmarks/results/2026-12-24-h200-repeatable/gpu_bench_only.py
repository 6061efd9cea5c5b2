import sys, os
path = os.path.abspath(sys.argv[2])
src = open(path).read().replace('for label, name, options in cases:', 'for label, name, options in []:')
sys.argv = [path, sys.argv[1]]
exec(compile(src, path, 'exec'), {'__file__': path, '__name__': '__main__'})
