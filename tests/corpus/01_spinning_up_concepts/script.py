print('my homework')
