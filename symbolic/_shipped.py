"""The generated numeric code of the built-in tasks and users
(symbolic/cache.py, "Shipped code of the paper's models"); written by
symbolic.cache.write_shipped() from the sympy derivation (sympy 1.14.0).
Do not edit: a change of symbolic/derive.py or symbolic/timing.py makes it
stale (unused) until it is written again."""

ENTRIES = {'path-human': {'key': {'derive_sha256': 'f0e946fb1a0af220a02b5f73c9f655bc4dae62dddfdf5dd26af222a70259e4f3',
                        'format': 1,
                        'task': 'path',
                        'user': 'human'},
                'payload': {'beta_e_zero': True,
                            'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, F, '
                                            's, K_h):\n'
                                            '    return [0, F*c*k_d*(1 - c_tau)/(k_d - '
                                            '1), c*c_tau]\n',
                            'coefficients_name': '_lambdifygenerated',
                            'rotation': None,
                            'rotation_name': None},
                'sha256': '684a4b3e9360e1943c166797bf3bb850ef7344182ef0900970cd7a0decfff312'},
 'path-perfect': {'key': {'derive_sha256': 'f0e946fb1a0af220a02b5f73c9f655bc4dae62dddfdf5dd26af222a70259e4f3',
                          'format': 1,
                          'task': 'path',
                          'user': 'perfect'},
                  'payload': {'beta_e_zero': True,
                              'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, '
                                              'F, s, K_h):\n'
                                              '    return [0, F*c*k_d*(1 - c_tau)/(k_d '
                                              '- 1), 0]\n',
                              'coefficients_name': '_lambdifygenerated',
                              'rotation': None,
                              'rotation_name': None},
                  'sha256': '671a61268eaeac9aec389b8696f3d55573246fa88b22e47816e9088621ea05c1'},
 'rcm-human': {'key': {'derive_sha256': 'f0e946fb1a0af220a02b5f73c9f655bc4dae62dddfdf5dd26af222a70259e4f3',
                       'format': 1,
                       'task': 'rcm',
                       'user': 'human'},
               'payload': {'beta_e_zero': True,
                           'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, F, '
                                           's, K_h):\n'
                                           '    return [0, F*c*k_d*(c_tau - 1)/(1 - '
                                           'k_d), c*c_tau]\n',
                           'coefficients_name': '_lambdifygenerated',
                           'rotation': 'def _lambdifygenerated(c, c_tau, k_d, F, s, '
                                       'K_h, T, age):\n'
                                       '    x0 = F*T*c\n'
                                       '    x1 = (1/2)*x0\n'
                                       '    return 2*sin(x1)*cos(age*x0 + '
                                       'x1)/(F*T*c)\n',
                           'rotation_name': '_lambdifygenerated'},
               'sha256': '84fe41eaa7d16432744c1fb25fb916ac24269a7bea2e29ceeb7a4f34a9f27c5c'},
 'rcm-perfect': {'key': {'derive_sha256': 'f0e946fb1a0af220a02b5f73c9f655bc4dae62dddfdf5dd26af222a70259e4f3',
                         'format': 1,
                         'task': 'rcm',
                         'user': 'perfect'},
                 'payload': {'beta_e_zero': True,
                             'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, F, '
                                             's, K_h):\n'
                                             '    return [0, F*c*k_d*(c_tau - 1)/(1 - '
                                             'k_d), 0]\n',
                             'coefficients_name': '_lambdifygenerated',
                             'rotation': 'def _lambdifygenerated(c, c_tau, k_d, F, s, '
                                         'K_h, T, age):\n'
                                         '    x0 = F*T*c\n'
                                         '    x1 = (1/2)*x0\n'
                                         '    return 2*sin(x1)*cos(age*x0 + '
                                         'x1)/(F*T*c)\n',
                             'rotation_name': '_lambdifygenerated'},
                 'sha256': 'a70c6689cc65e7be25fcf2772fa4eb588eebc5439d29b5ca175eeb0d6c11a006'}}
